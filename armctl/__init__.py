"""armctl: a controller for serial-servo robot arms described by a Denavit–Hartenberg table.

The names a user needs, flat: the arm description (:func:`load_arm` → :class:`Arm`), its kinematics (``arm.fk``,
``arm.jacobian``, ``arm.ik`` → :class:`IKResult`), the motion layer (:class:`Controller`, :class:`SafetyGate`,
:class:`GatedCommand`, :class:`Trajectory` and its files), the backends (:func:`make_backend`), every error and
the pose helpers. SI units throughout: rad, m, s; poses (4, 4) float64.

``import armctl`` needs only numpy: MuJoCo, numba and the serial stack are imported by the modules that use them
(the twin backend, the first IK solve, the Dynamixel backend).
"""

from __future__ import annotations

from armctl._version import __version__
from armctl.errors import (
    ArmctlError,
    BackendError,
    CommunicationError,
    ConfigError,
    CRCError,
    DeformError,
    FollowerFault,
    Interrupted,
    LeaderLost,
    MissingDependencyError,
    ParameterError,
    PeerMismatchError,
    PlanningError,
    PortLost,
    ProtocolError,
    RemoteError,
    ServerLost,
    ServoError,
    TrajectoryError,
    UnreachableError,
    UsageError,
    WatchdogStop,
)
from armctl.kinematics.ik import IKResult, IKStatus
from armctl.model.arm import Arm, Bus, DHConvention, Gripper, Joint, OperatingMode, Servo
from armctl.model.arm_file import load_arm, parse_arm
from armctl.motion.backend import Backend, BackendKind, make_backend
from armctl.motion.controller import Controller, RunReport
from armctl.motion.gate import GatedCommand, SafetyGate
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from armctl.rig.rig_file import load_rig
from armctl.transforms import pose, rpy_from_matrix, rpy_to_matrix

__all__ = [
    # the arm as data
    "Arm",
    "Bus",
    "DHConvention",
    "Gripper",
    "Joint",
    "OperatingMode",
    "Servo",
    "load_arm",
    "parse_arm",
    "load_rig",
    # kinematics
    "IKResult",
    "IKStatus",
    # motion
    "Controller",
    "RunReport",
    "SafetyGate",
    "GatedCommand",
    "Trajectory",
    "read_trajectory",
    "write_trajectory",
    "Backend",
    "BackendKind",
    "make_backend",
    # errors
    "ArmctlError",
    "UsageError",
    "ParameterError",
    "ConfigError",
    "TrajectoryError",
    "DeformError",
    "PlanningError",
    "UnreachableError",
    "BackendError",
    "CommunicationError",
    "PortLost",
    "WatchdogStop",
    "LeaderLost",
    "FollowerFault",
    "ProtocolError",
    "RemoteError",
    "ServerLost",
    "CRCError",
    "ServoError",
    "PeerMismatchError",
    "MissingDependencyError",
    "Interrupted",
    # poses
    "pose",
    "rpy_from_matrix",
    "rpy_to_matrix",
    "__version__",
]
