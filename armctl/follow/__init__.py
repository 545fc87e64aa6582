"""Leader → follower teleoperation: joint mapping by name (:mod:`.mapping`), jerk-limited online smoothing with
``ruckig`` (:mod:`.smoothing`), one pair's start-up approach, tracking and fault budgets (:mod:`.pair`), the loop
that runs N pairs on one clock (:mod:`.loop`) and the per-tick recording (:mod:`.record`)."""
