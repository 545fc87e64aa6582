"""Where the tool is: DH forward kinematics and the geometric Jacobian (:mod:`.chain`), damped least-squares IK (:mod:`.ik`). Pure numpy."""
