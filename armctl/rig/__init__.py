"""Several arms in one world: a rig file (TOML) parsed into a frozen tree of fixed frames and arms (:mod:`.tree`,
:mod:`.rig_file`), forward kinematics and Jacobians of every frame by one depth-first traversal (:mod:`.kinematics`),
and IK for several end-effector goals at once (:mod:`.ik`)."""
