"""The Koch v1.1 leader and follower as the vendors' material describes them (see :mod:`tests.kinematics.vendor_models`
for the data types and the numpy forward kinematics; the derivation: ``hardware_configs/README.md``, "Koch v1.1")."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tests.kinematics.vendor_models import (
    Z_AXIS,
    ZERO,
    Vec3,
    VendorArm,
    VendorJoint,
    homogeneous,
    rodrigues,
)

# Koch v1.1 (LeRobot). Follower: s1lent4gnt/koch-v1-1 simulation/follower.urdf (exported from the vendor CAD).
# Leader: no URDF; the servo axis lines measured in the vendor CAD assembly (jess-moss/koch-v1-1,
# hardware/leader/STEP/Leader_Arm.STEP), written below as a URDF-style chain.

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


KOCH_ARMS = {"koch_v1_1_follower": KOCH_FOLLOWER, "koch_v1_1_leader": KOCH_LEADER}
