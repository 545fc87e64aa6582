"""The vendors' own kinematic descriptions of the shipped real arms, written down as plain numbers, and a forward
kinematics of them computed with nothing but numpy (URDF joint chains, products of exponentials).

``tests/kinematics/test_vendor_models.py`` and ``test_koch_models.py`` hold ``armctl.load_arm(...).fk`` to these.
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

# --------------------------------------------------------------------------------------------------------------
# Koch v1.1 (LeRobot). Follower: s1lent4gnt/koch-v1-1 simulation/follower.urdf (exported from the vendor CAD).
# Leader: no URDF; the servo axis lines measured in the vendor CAD assembly (jess-moss/koch-v1-1,
# hardware/leader/STEP/Leader_Arm.STEP), written below as a URDF-style chain.
# --------------------------------------------------------------------------------------------------------------

_RPM = 2.0 * math.pi / 60.0
XL430_VELOCITY_LIMIT = 265 * 0.229 * _RPM  # rad/s, e-Manual factory Velocity Limit (0.229 rev/min units)
XL330_M288_VELOCITY_LIMIT = 445 * 0.229 * _RPM

# follower.urdf joint origins (rpy all 0) and axes, joint_1 .. joint_5; joint_6 is the gripper hinge.
KOCH_URDF_JOINTS: tuple[tuple[Vec3, Vec3], ...] = (
    ((0.012, 0.0, 0.0409), (0.0, 0.0, -1.0)),
    ((0.0, -0.0209, 0.0154), (0.0, 1.0, 0.0)),
    ((-0.0148, 0.0065, 0.1083), (0.0, 1.0, 0.0)),
    ((-0.10048, 5e-05, 0.0026999), (0.0, 1.0, 0.0)),
    ((-0.045, 0.013097, 0.0), (1.0, 0.0, 0.0)),
)
KOCH_URDF_GRIPPER: tuple[Vec3, Vec3] = ((-0.01315, -0.0075, 0.0145), (0.0, 0.0, -1.0))
# Servo positive sense (horn outward normal, LeRobot Drive_Mode 0) against the URDF axes, measured in the vendor
# STEP assembly: pan and lift servos face against the URDF axis, elbow and flex along it, roll and gripper against.
KOCH_FOLLOWER_SIGNS = (-1.0, -1.0, 1.0, 1.0, -1.0)
KOCH_FOLLOWER_GRIPPER_SIGN = -1.0
# armctl's q = 0 in URDF angles: upper arm vertical, forearm horizontal, wrist straight.
_UPPER_ARM_TILT = math.atan2(0.0148, 0.1083)  # URDF zero: the upper arm leans back by this
_FOREARM_TILT = math.atan2(0.0026999, 0.10048)  # ... and the forearm rises by this, relative to the upper arm's 90 deg
KOCH_FOLLOWER_OFFSETS = (0.0, _UPPER_ARM_TILT, -(_UPPER_ARM_TILT + _FOREARM_TILT), _FOREARM_TILT, 0.0)
# Menagerie low_cost_robot_arm.xml "approximate joint limits" on the URDF's frames (its elbow axis is -y:
# -1.57 .. 1.45 there is -1.45 .. 1.57 on the URDF's +y), gripper -1.60 .. 0.032.
KOCH_MENAGERIE_LIMITS = ((-2.2, 2.2), (-1.57, 0.6), (-1.45, 1.57), (-2.0, 2.0), (-3.14, 3.14))
KOCH_MENAGERIE_GRIPPER = (-1.60, 0.032)
# armctl world <- URDF base_link: turned 180 deg about z, origin on the pan axis at the plate's underside.
KOCH_FOLLOWER_WORLD = homogeneous(rodrigues(Z_AXIS, math.pi), rodrigues(Z_AXIS, math.pi) @ np.array([-0.012, 0.0, 0.0]))
# Tool in link_5: 10 mm behind the fixed jaw's tip (x = -0.0689 in link_5 at the tip), on its inner face (y = 0.0089);
# world-aligned at q = 0, where link_5 is base_link turned by the offsets' sum (0) -> Rz(pi) from the world turn.
KOCH_FOLLOWER_TOOL: tuple[Vec3, Vec3] = ((-0.0589, 0.0089, 0.0), (0.0, 0.0, math.pi))


# The vendor CAD (jess-moss/koch-v1-1 hardware/follower/STEP/Follower_Arm.STEP, mm, y up): each servo's horn axis
# (a point on it, the horn's outward normal), shoulder_pan .. wrist_roll, then the gripper servo. ROBOTIS' part
# files put the horn axis at x = 5.45, y = 116.6 along +z (XL430-W250, horn face z = -62.04) and at x = 4.15,
# y = 221.06 along -z (XL330-M288, horn face z = 18.89).
KOCH_FOLLOWER_CAD_LINES: tuple[tuple[Vec3, Vec3], ...] = (
    ((-5.45, -62.04, 116.6), (0.0, 1.0, 0.0)),
    ((15.1358, -46.6367, 118.7442), (0.9946191, 0.0, 0.1035996)),
    ((-23.1306, 58.6057, 144.4316), (-0.9946191, 0.0, -0.1035996)),
    ((-33.6403, 60.9694, 244.3657), (-0.9946191, 0.0, -0.1035996)),
    ((-18.5306, 16.4208, 252.321), (-0.0146323, -0.9899756, 0.1404785)),
)
KOCH_FOLLOWER_CAD_GRIPPER: tuple[Vec3, Vec3] = ((-12.7513, 5.4492, 269.2305), (-0.1025611, 0.1412385, 0.9846486))
# Where the URDF's base_link sits in that assembly: its mesh is the Follower_Base part (vertices agree to 5e-5 mm),
# placed with its origin at (-5.45, -102.937, 128.604) mm and x_bl = -z_cad, y_bl = -x_cad, z_bl = +y_cad (up).
KOCH_FOLLOWER_CAD_BASE = homogeneous(
    np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]), np.array([-5.45, -102.937, 128.60434]) / 1000.0
)
# ... and the CAD's pose in the URDF's joint angles (deg), fitted to the lines above (residual 0.2 mm).
KOCH_FOLLOWER_CAD_POSE_URDF = (5.947535, -7.878113, 7.682114, -81.684491, 0.000867)
# The moving jaw (Follower_Gripper_Moving_Part) lies on link_5's -y side of the roll axis; a point of it:
KOCH_FOLLOWER_MOVING_JAW: Vec3 = (-0.04, -0.01, 0.0)


def _koch_limits(k: int) -> tuple[float, float]:
    lo, hi = KOCH_MENAGERIE_LIMITS[k]
    s, c = KOCH_FOLLOWER_SIGNS[k], KOCH_FOLLOWER_OFFSETS[k]
    a, b = s * (lo - c), s * (hi - c)
    return min(a, b), max(a, b)


_KOCH_NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
_KOCH_FOLLOWER_MODELS = ("XL430-W250", "XL430-W250", "XL330-M288", "XL330-M288", "XL330-M288")
_KOCH_VELOCITIES = (XL430_VELOCITY_LIMIT,) * 2 + (XL330_M288_VELOCITY_LIMIT,) * 3


def _gripper_servo_angle(urdf_angle: float) -> float:
    return urdf_angle / KOCH_FOLLOWER_GRIPPER_SIGN


KOCH_FOLLOWER = VendorArm(
    config="koch_v1_1_follower.toml",
    joints=tuple(
        VendorJoint(
            _KOCH_NAMES[k],
            xyz,
            ZERO,
            axis,
            *_koch_limits(k),
            _KOCH_VELOCITIES[k],
            k + 1,
            _KOCH_FOLLOWER_MODELS[k],
            sign=KOCH_FOLLOWER_SIGNS[k],
            offset=KOCH_FOLLOWER_OFFSETS[k],
        )
        for k, (xyz, axis) in enumerate(KOCH_URDF_JOINTS)
    ),
    tool_chain=(KOCH_FOLLOWER_TOOL,),
    gripper_id=6,
    gripper_model="XL330-M288",
    gripper_open=_gripper_servo_angle(KOCH_MENAGERIE_GRIPPER[0]),
    gripper_closed=_gripper_servo_angle(KOCH_MENAGERIE_GRIPPER[1]),
    gripper_tol=math.radians(0.01),  # the file keeps limits and gripper angles to 0.01 deg
    port="/dev/ttyACM0",
    limit_tol=math.radians(0.01),
    world=KOCH_FOLLOWER_WORLD,
)

# Leader: servo axis lines in the vendor CAD assembly (mm, y up), each a point on the axis (the horn face centre)
# and the horn's outward normal (the servo's positive axis with Drive_Mode 0), shoulder_pan .. wrist_roll, then the
# trigger's servo. Read from Leader_Arm.STEP: the XL330-M077's horn axis in ROBOTIS' part file is the line
# y = 106.52, z = 77.81 along -x (the horn protrudes 3 mm on the -x face, x = -3.34), placed by each
# NEXT_ASSEMBLY_USAGE_OCCURRENCE's transformation.
KOCH_LEADER_CAD_LINES: tuple[tuple[Vec3, Vec3], ...] = (
    ((-10.5037, 64.8083, 0.0016), (0.0, 1.0, 0.0)),
    ((-10.5037, 77.81, 14.4966), (0.0, 0.0, 1.0)),
    ((-46.6172, 173.9208, 14.5966), (0.0, 0.0, 1.0)),
    ((-147.0057, 168.9277, -14.0466), (0.0, 0.0, -1.0)),
    ((-156.432, 124.9285, 1.457), (-0.2096977, -0.9777663, 0.0)),
)
KOCH_LEADER_CAD_TRIGGER: tuple[Vec3, Vec3] = ((-173.9476, 115.0808, 0.4562), (-0.9777663, 0.2096977, 0.0))
KOCH_LEADER_CAD_TRIGGER_CENTROID: Vec3 = (-171.184, 104.094, 7.907)  # mean of Leader_Gripper_Trigger's vertices
KOCH_LEADER_HANDLE_LENGTH = 0.075  # m: Leader_Gripper_Handle spans 0 .. 75 mm along the roll axis from the horn face
# CAD -> armctl world (m): origin on the pan axis at the Leader_Platform's underside (CAD y = -15.188 mm),
# x = the arm's reach = CAD -x, y = CAD +z, z = CAD +y (up).
KOCH_LEADER_CAD_ORIGIN: Vec3 = (-10.504, -15.188, 0.0)
KOCH_LEADER_CAD_ROTATION = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
# LeRobot writes Drive_Mode 1 (inverted) on the leader's elbow_flex only: its positive sense is -horn.
KOCH_LEADER_DRIVE_SIGNS = (1.0, 1.0, -1.0, 1.0, 1.0)
# The CAD pose in armctl's joint angles (rad): the chain turned from it to q = 0 by the same geometric rules as
# the follower (tests/kinematics/test_koch_models.py checks that q = 0 is that pose).
KOCH_LEADER_CAD_POSE = tuple(
    math.radians(a) for a in (0.0, 20.593659932203824, 17.746218492668348, -75.04792308847556, 0.0)
)


def koch_leader_world(p_mm: Vec3) -> NDArray[np.float64]:
    """A CAD point (mm) in armctl's world frame (m)."""
    return KOCH_LEADER_CAD_ROTATION @ ((np.asarray(p_mm) - np.asarray(KOCH_LEADER_CAD_ORIGIN)) / 1000.0)


def koch_leader_lines() -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """(point, positive axis) of each leader joint in the world at the CAD pose."""
    return [
        (koch_leader_world(p), s * (KOCH_LEADER_CAD_ROTATION @ np.asarray(u)))
        for (p, u), s in zip(KOCH_LEADER_CAD_LINES, KOCH_LEADER_DRIVE_SIGNS)
    ]


def _koch_leader_vendor_arm() -> VendorArm:
    """The CAD lines as a URDF-style chain: every link frame world-aligned at the CAD pose, origins on the axes."""
    lines = koch_leader_lines()
    joints, previous = [], np.zeros(3)
    for k, (p, u) in enumerate(lines):
        lo, hi = KOCH_FOLLOWER.joints[k].lower, KOCH_FOLLOWER.joints[k].upper
        joints.append(
            VendorJoint(
                _KOCH_NAMES[k],
                _vec3(p - previous),
                ZERO,
                _vec3(u),
                lo,
                hi,
                _KOCH_VELOCITIES[k],
                k + 1,
                "XL330-M077",
                offset=-KOCH_LEADER_CAD_POSE[k],
            )
        )
        previous = p
    # tool: the handle's end on the roll axis; world-aligned at q = 0, i.e. the last link turned back from the CAD pose
    p5 = lines[-1][0]
    tip = koch_leader_world(KOCH_LEADER_CAD_LINES[-1][0]) + KOCH_LEADER_HANDLE_LENGTH * (
        KOCH_LEADER_CAD_ROTATION @ np.asarray(KOCH_LEADER_CAD_LINES[-1][1])
    )
    R = np.eye(3)
    for (_, u), q in zip(lines, KOCH_LEADER_CAD_POSE):
        R = R @ rodrigues(u, -q)  # frames are world-aligned at the CAD pose, so this is link 5 at q = 0 ...
    rpy = _matrix_to_rpy(R.T)  # ... and the tool undoes it
    return VendorArm(
        config="koch_v1_1_leader.toml",
        joints=tuple(joints),
        tool_chain=((_vec3(tip - p5), rpy),),
        gripper_id=6,
        gripper_model="XL330-M077",
        gripper_open=KOCH_FOLLOWER.gripper_open,  # placeholders copied from the follower (no published range)
        gripper_closed=KOCH_FOLLOWER.gripper_closed,
        gripper_tol=math.radians(0.01),
        port="/dev/ttyACM1",
        limit_tol=math.radians(0.01),
        fk_tol=5e-5,  # the file rounds the CAD lengths to 0.01 mm
        axis_tol=1e-6,  # the CAD axis directions above carry 7 digits
    )


def _vec3(v: NDArray[np.float64]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _matrix_to_rpy(R: NDArray[np.float64]) -> Vec3:
    """URDF roll-pitch-yaw of R = Rz(yaw) Ry(pitch) Rx(roll) (away from pitch = +-90 deg)."""
    return (math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))), math.atan2(R[1, 0], R[0, 0]))


KOCH_LEADER = _koch_leader_vendor_arm()

URDF_ARMS = {
    "open_manipulator_x": OPEN_MANIPULATOR_X,
    "wx250s": WX250S.urdf,
    "vx300s": VX300S.urdf,
    "koch_v1_1_follower": KOCH_FOLLOWER,
    "koch_v1_1_leader": KOCH_LEADER,
}
