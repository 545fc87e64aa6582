"""The vendors' own kinematic descriptions of the shipped real arms, written down as plain numbers, and a forward
kinematics of them computed with nothing but numpy (URDF joint chains, products of exponentials).

``tests/kinematics/test_vendor_models.py`` and ``test_koch_models.py`` hold ``armctl.load_arm(...).fk`` to these;
the Koch v1.1 data is in :mod:`tests.kinematics.vendor_koch`.
Where every number comes from: ``hardware_configs/README.md``. A vendor chain may use other joint angles than the
armctl file: ``q_vendor = offset + sign * q`` per joint (the Koch arms; identity for the others).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
X_AXIS: Vec3 = (1.0, 0.0, 0.0)
Y_AXIS: Vec3 = (0.0, 1.0, 0.0)
Z_AXIS: Vec3 = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class VendorJoint:
    """One revolute joint of a vendor chain: origin in the parent link, axis in the child link.

    ``lower``/``upper`` (rad) and ``velocity`` (rad/s) are the vendor's numbers in armctl's joint angle;
    ``sign``/``offset`` map armctl's angle onto the vendor chain's: ``q_vendor = offset + sign * q``.
    """

    name: str
    xyz: Vec3
    rpy: Vec3
    axis: Vec3
    lower: float
    upper: float
    velocity: float
    servo_id: int
    servo_model: str
    secondary_id: int | None = None
    sign: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class VendorArm:
    config: str
    joints: tuple[VendorJoint, ...]
    # fixed joints from the last moving link to the tool link, as (xyz, rpy)
    tool_chain: tuple[tuple[Vec3, Vec3], ...]
    gripper_id: int
    gripper_model: str
    gripper_open: float  # servo angle, rad
    gripper_closed: float  # servo angle, rad
    gripper_tol: float  # how exactly the file has to match the two angles above, rad
    port: str = "/dev/ttyUSB0"
    limit_tol: float = 1e-12  # rad (rad/s for velocities): how exactly the file carries the vendor's limits
    fk_tol: float = 1e-9  # m / rotation-matrix entries: how exactly the file reproduces the vendor chain
    axis_tol: float = 1e-9  # how exactly the DH z axes are the vendor's joint axes (unit-vector components)
    world: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))  # armctl world <- vendor base link


def _hat(w: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rodrigues(axis: NDArray[np.float64] | Vec3, angle: float) -> NDArray[np.float64]:
    """exp([axis] angle) for an axis (normalised here)."""
    a = np.asarray(axis, dtype=float)
    K = _hat(a / np.linalg.norm(a))
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def urdf_rpy(rpy: Vec3) -> NDArray[np.float64]:
    roll, pitch, yaw = rpy
    return rodrigues(Z_AXIS, yaw) @ rodrigues(Y_AXIS, pitch) @ rodrigues(X_AXIS, roll)


def homogeneous(R: NDArray[np.float64], p: NDArray[np.float64] | Vec3) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def vendor_angles(vendor: VendorArm, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The vendor chain's joint angles for armctl's ``q`` (rad)."""
    return np.array([j.offset + j.sign * qi for j, qi in zip(vendor.joints, q)])


def urdf_chain(vendor: VendorArm, q: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """World poses of each joint frame (after its origin, before its rotation), then the tool pose; ``q`` is
    armctl's joint angle (rad)."""
    T = vendor.world.copy()
    frames = []
    for joint, qv in zip(vendor.joints, vendor_angles(vendor, q)):
        T = T @ homogeneous(urdf_rpy(joint.rpy), joint.xyz)
        frames.append(T.copy())
        T = T @ homogeneous(rodrigues(joint.axis, float(qv)), ZERO)
    for xyz, rpy in vendor.tool_chain:
        T = T @ homogeneous(urdf_rpy(rpy), xyz)
    frames.append(T)
    return frames


def urdf_fk(vendor: VendorArm, q: NDArray[np.float64]) -> NDArray[np.float64]:
    return urdf_chain(vendor, q)[-1]


def world_axis(vendor: VendorArm, frames: list[NDArray[np.float64]], k: int) -> NDArray[np.float64]:
    """Joint k's positive axis in the world (the vendor axis times its sign), from ``urdf_chain`` frames."""
    joint = vendor.joints[k]
    a = np.asarray(joint.axis, dtype=float)
    return joint.sign * (frames[k][:3, :3] @ (a / np.linalg.norm(a)))


def poe_fk(M: NDArray[np.float64], slist: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Space-frame product of exponentials e^[S1]q1 ... e^[Sn]qn M (unit-omega screws)."""
    T = np.eye(4)
    for screw, theta in zip(slist, q):
        w, v = screw[:3], screw[3:]
        W = _hat(w)
        R = rodrigues(w, float(theta))
        G = theta * np.eye(3) + (1.0 - math.cos(theta)) * W + (theta - math.sin(theta)) * (W @ W)
        T = T @ homogeneous(R, G @ v)
    return T @ M


def random_in_limits(vendor: VendorArm, seed: int, n: int = 200) -> NDArray[np.float64]:
    """``n`` armctl joint vectors drawn uniformly inside the vendor's limits."""
    lower = np.array([j.lower for j in vendor.joints])
    upper = np.array([j.upper for j in vendor.joints])
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, len(vendor.joints)))


# --------------------------------------------------------------------------------------------------------------
# ROBOTIS OpenMANIPULATOR-X
# --------------------------------------------------------------------------------------------------------------

# open_manipulator_x.urdf.xacro: link1 (= world) -> joint1 .. joint4 -> link5; end_effector_joint (fixed)
# link5 -> end_effector_link. All XM430-W350-T, ids 11..14, gripper 15.
OPEN_MANIPULATOR_X = VendorArm(
    config="open_manipulator_x.toml",
    joints=(
        VendorJoint("joint1", (0.012, 0.0, 0.017), ZERO, Z_AXIS, -math.pi, math.pi, 4.8, 11, "XM430-W350"),
        VendorJoint("joint2", (0.0, 0.0, 0.0595), ZERO, Y_AXIS, -1.5, 1.5, 4.8, 12, "XM430-W350"),
        VendorJoint("joint3", (0.024, 0.0, 0.128), ZERO, Y_AXIS, -1.5, 1.4, 4.8, 13, "XM430-W350"),
        VendorJoint("joint4", (0.124, 0.0, 0.0), ZERO, Y_AXIS, -1.7, 1.97, 4.8, 14, "XM430-W350"),
    ),
    tool_chain=(((0.126, 0.0, 0.0), ZERO),),
    gripper_id=15,
    gripper_model="XM430-W350",
    # ros2_control xacro: revolute_max -1.52 rad <-> finger 0.019 m (open), revolute_min 0.92 rad <-> -0.01 m
    gripper_open=-1.52,
    gripper_closed=0.92,
    gripper_tol=1e-12,
)

# --------------------------------------------------------------------------------------------------------------
# Interbotix X-series (URDF, motor-config YAML, Modern Robotics M / Slist)
# --------------------------------------------------------------------------------------------------------------

_INTERBOTIX_PI = math.pi - 0.00001  # the xacros' pi_offset = 0.00001


def interbotix_finger_to_servo(finger: float, horn_radius: float, arm_length: float) -> float:
    """Servo angle (rad) at which one finger is ``finger`` m from the horn centre (Interbotix linkage model).

    The Interbotix driver maps a horn angle t to ``horn_radius*sin(t) + sqrt(arm_length**2 - (horn_radius*cos(t))**2)``;
    this inverts that map by bisection on [-pi/2, pi/2], where it is increasing.
    """

    def finger_at(t: float) -> float:
        return horn_radius * math.sin(t) + math.sqrt(arm_length**2 - (horn_radius * math.cos(t)) ** 2)

    lo, hi = -math.pi / 2, math.pi / 2
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if finger_at(mid) < finger else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class InterbotixArm:
    """An Interbotix arm: its URDF chain, its Modern Robotics description and its motor-config tick limits."""

    urdf: VendorArm
    M: NDArray[np.float64]  # home pose of ee_gripper_link in base_link
    slist: NDArray[np.float64]  # space-frame screw axes, one row per joint: (omega, v)
    tick_limits: dict[str, tuple[int, int]]  # Min/Max_Position_Limit (2048 = 0 rad, 4096 per turn)


def _interbotix_joint(
    name: str, xyz: Vec3, axis: Vec3, limits: tuple[float, float] | None, servo_id: int, model: str, **kw: int
) -> VendorJoint:
    lower, upper = (
        (-_INTERBOTIX_PI, _INTERBOTIX_PI) if limits is None else (math.radians(limits[0]), math.radians(limits[1]))
    )
    return VendorJoint(name, xyz, ZERO, axis, lower, upper, math.pi, servo_id, model, **kw)


# WidowX-250 6DOF, wx250s.urdf.xacro: base_link -> waist .. wrist_rotate -> gripper_link; then fixed joints
# ee_arm (0.043), gripper_bar (0), ee_bar (0.023), ee_gripper (0.027575) -> ee_gripper_link.
# IDs / shadows from config/wx250s.yaml, models from the Trossen spec page, M / Slist from mr_descriptions.py.
WX250S = InterbotixArm(
    urdf=VendorArm(
        config="wx250s.toml",
        joints=(
            _interbotix_joint("waist", (0.0, 0.0, 0.072), Z_AXIS, None, 1, "XM430-W350"),
            _interbotix_joint("shoulder", (0.0, 0.0, 0.03865), Y_AXIS, (-108, 114), 2, "XM430-W350", secondary_id=3),
            _interbotix_joint("elbow", (0.04975, 0.0, 0.25), Y_AXIS, (-123, 92), 4, "XM430-W350", secondary_id=5),
            _interbotix_joint("forearm_roll", (0.175, 0.0, 0.0), X_AXIS, None, 6, "XM430-W350"),
            _interbotix_joint("wrist_angle", (0.075, 0.0, 0.0), Y_AXIS, (-100, 123), 7, "XM430-W350"),
            _interbotix_joint("wrist_rotate", (0.065, 0.0, 0.0), X_AXIS, None, 8, "XL430-W250"),
        ),
        tool_chain=(((0.043, 0.0, 0.0), ZERO), (ZERO, ZERO), ((0.023, 0.0, 0.0), ZERO), ((0.027575, 0.0, 0.0), ZERO)),
        gripper_id=9,
        gripper_model="XL430-W250",
        # finger travel 0.015 .. 0.037 m (URDF left_finger limits); horn_radius 0.014, arm_length 0.024 (yaml)
        gripper_open=interbotix_finger_to_servo(0.037, 0.014, 0.024),
        gripper_closed=interbotix_finger_to_servo(0.015, 0.014, 0.024),
        gripper_tol=math.radians(0.01),  # the file keeps these two derived angles to 0.01 deg
    ),
    M=np.array([[1.0, 0.0, 0.0, 0.458325], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.36065], [0.0, 0.0, 0.0, 1.0]]),
    slist=np.array(
        [
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, -0.11065, 0.0, 0.0],
            [0.0, 1.0, 0.0, -0.36065, 0.0, 0.04975],
            [1.0, 0.0, 0.0, 0.0, 0.36065, 0.0],
            [0.0, 1.0, 0.0, -0.36065, 0.0, 0.29975],
            [1.0, 0.0, 0.0, 0.0, 0.36065, 0.0],
        ]
    ),
    tick_limits={"shoulder": (819, 3345), "elbow": (648, 3094), "wrist_angle": (910, 3447)},
)

# ViperX-300 6DOF, vx300s.urdf.xacro (humble): waist 0.079, shoulder 0.04805, elbow (0.05955, 0, 0.3),
# forearm_roll 0.2, wrist_angle 0.1, wrist_rotate 0.069744; fixed ee_arm 0.042825, gripper_bar 0, ee_bar 0.025875,
# ee_gripper 0.0385 -> ee_gripper_link. IDs / shadows / tick limits / linkage from config/vx300s.yaml, models
# (XM540-W270 ids 1-7, XM430-W350 ids 8-9) from the Trossen spec page, M / Slist from mr_descriptions.py.
VX300S = InterbotixArm(
    urdf=VendorArm(
        config="vx300s.toml",
        joints=(
            _interbotix_joint("waist", (0.0, 0.0, 0.079), Z_AXIS, None, 1, "XM540-W270"),
            _interbotix_joint("shoulder", (0.0, 0.0, 0.04805), Y_AXIS, (-106, 72), 2, "XM540-W270", secondary_id=3),
            _interbotix_joint("elbow", (0.05955, 0.0, 0.3), Y_AXIS, (-101, 92), 4, "XM540-W270", secondary_id=5),
            _interbotix_joint("forearm_roll", (0.2, 0.0, 0.0), X_AXIS, None, 6, "XM540-W270"),
            _interbotix_joint("wrist_angle", (0.1, 0.0, 0.0), Y_AXIS, (-107, 128), 7, "XM540-W270"),
            _interbotix_joint("wrist_rotate", (0.069744, 0.0, 0.0), X_AXIS, None, 8, "XM430-W350"),
        ),
        tool_chain=(
            ((0.042825, 0.0, 0.0), ZERO),
            (ZERO, ZERO),
            ((0.025875, 0.0, 0.0), ZERO),
            ((0.0385, 0.0, 0.0), ZERO),
        ),
        gripper_id=9,
        gripper_model="XM430-W350",
        # finger travel 0.021 .. 0.057 m (URDF finger_limit_lower/upper); horn_radius 0.022, arm_length 0.036 (yaml)
        gripper_open=interbotix_finger_to_servo(0.057, 0.022, 0.036),
        gripper_closed=interbotix_finger_to_servo(0.021, 0.022, 0.036),
        gripper_tol=math.radians(0.01),
    ),
    M=np.array([[1.0, 0.0, 0.0, 0.536494], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.42705], [0.0, 0.0, 0.0, 1.0]]),
    slist=np.array(
        [
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, -0.12705, 0.0, 0.0],
            [0.0, 1.0, 0.0, -0.42705, 0.0, 0.05955],
            [1.0, 0.0, 0.0, 0.0, 0.42705, 0.0],
            [0.0, 1.0, 0.0, -0.42705, 0.0, 0.35955],
            [1.0, 0.0, 0.0, 0.0, 0.42705, 0.0],
        ]
    ),
    tick_limits={"shoulder": (841, 2867), "elbow": (898, 3094), "wrist_angle": (830, 3504)},
)

INTERBOTIX_ARMS = {"wx250s": WX250S, "vx300s": VX300S}

URDF_ARMS = {
    "open_manipulator_x": OPEN_MANIPULATOR_X,
    "wx250s": WX250S.urdf,
    "vx300s": VX300S.urdf,
}
