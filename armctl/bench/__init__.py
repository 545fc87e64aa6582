"""Measurements behind ``armctl bench``: kinematics, the twin, the control loop, the bus."""
