"""The arm in MuJoCo: the MJCF model generated from an Arm (:mod:`.mjcf`, drawn with :mod:`.geometry`), pictures
(:mod:`.render`), the servo feed-forward (:mod:`.feedforward`), the MuJoCo backend (:mod:`.backend`) and the twin
behind the virtual bus (:mod:`.bus_physics`)."""
