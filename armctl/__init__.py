"""armctl: a controller for serial-servo robot arms described by a Denavit–Hartenberg table.

``import armctl`` needs only numpy; MuJoCo and the serial stack are imported by the modules that use them.
"""

from __future__ import annotations

from armctl._version import __version__
from armctl.errors import ArmctlError, BackendError, ConfigError, TrajectoryError
from armctl.model.arm import Arm, Bus, DHConvention, Gripper, Joint, OperatingMode, Servo
from armctl.model.arm_file import load_arm, parse_arm
from armctl.transforms import pose, rpy_from_matrix, rpy_to_matrix

__all__ = [
    "Arm",
    "Bus",
    "DHConvention",
    "Gripper",
    "Joint",
    "OperatingMode",
    "Servo",
    "load_arm",
    "parse_arm",
    "ArmctlError",
    "BackendError",
    "ConfigError",
    "TrajectoryError",
    "pose",
    "rpy_from_matrix",
    "rpy_to_matrix",
    "__version__",
]
