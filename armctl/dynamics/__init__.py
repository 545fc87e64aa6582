"""The arm's nominal physics: link bodies, masses and inertias (:mod:`.bodies`), servo drive parameters (:mod:`.drives`).

Used by the twin and by the real servos' feed-forward alike, which is why it is not inside :mod:`armctl.twin`."""
