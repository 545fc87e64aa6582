"""The shipped vendor arm descriptions reproduce the vendors' own kinematics.

The DH tables in ``hardware_configs/open_manipulator_x.toml`` and ``hardware_configs/wx250s.toml`` were
derived by hand. Here the vendors' data is written down as plain numbers (URDF joint origins and axes, and
for the WidowX the Modern Robotics home pose ``M`` and screw list ``Slist``), a vendor forward kinematics is
computed from it with nothing but numpy, and ``armctl.load_arm(...).fk`` has to agree to 1e-9 everywhere
inside the joint limits. Limits, servo ids/models and the shadow servos are checked against the same data.

Where the numbers come from (see ``hardware_configs/README.md`` for the full table):

* OpenMANIPULATOR-X: ROBOTIS-GIT/open_manipulator,
  ``open_manipulator_x_description/urdf/open_manipulator_x.urdf.xacro`` (joints, limits, velocity,
  ``end_effector_joint``), ``open_manipulator_libs/src/open_manipulator.cpp`` (ids 11..15) and
  ``open_manipulator_x_description/ros2_control/open_manipulator_x_system.ros2_control.xacro``
  (ids, gripper servo angles).
* WidowX-250 6DOF: Interbotix/interbotix_ros_manipulators,
  ``interbotix_ros_xsarms/interbotix_xsarm_descriptions/urdf/wx250s.urdf.xacro`` and
  ``interbotix_ros_xsarms/interbotix_xsarm_control/config/wx250s.yaml``; Interbotix/interbotix_ros_toolboxes,
  ``interbotix_xs_toolbox/interbotix_xs_modules/interbotix_xs_modules/xs_robot/mr_descriptions.py``
  (``class wx250s``); TrossenRobotics/interbotix_xsarms_docs ``specifications/wx250s.rst`` (servo models).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import armctl

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "hardware_configs"

TOL = 1e-9
N_RANDOM = 200


# --------------------------------------------------------------------------------------------------------------
# Vendor data, transcribed
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VendorJoint:
    """One URDF revolute joint: origin in the parent link, axis in the child link, limits in rad."""

    name: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float  # rad/s
    servo_id: int
    servo_model: str
    secondary_id: int | None = None


@dataclass(frozen=True)
class VendorArm:
    config: str
    joints: tuple[VendorJoint, ...]
    # fixed joints from the last moving link to the tool link, as (xyz, rpy)
    tool_chain: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]
    gripper_id: int
    gripper_model: str
    gripper_open: float  # servo angle, rad
    gripper_closed: float  # servo angle, rad
    gripper_tol: float  # how exactly the file has to match the two angles above, rad


ZERO = (0.0, 0.0, 0.0)
X_AXIS, Y_AXIS, Z_AXIS = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)

# OpenMANIPULATOR-X, open_manipulator_x.urdf.xacro: link1 (= world) -> joint1 .. joint4 -> link5;
# end_effector_joint (fixed) link5 -> end_effector_link. All XM430-W350-T, ids 11..14, gripper 15.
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

_WX_PI = math.pi - 0.00001  # wx250s.urdf.xacro: pi_offset = 0.00001


def _interbotix_finger_to_servo(finger: float, horn_radius: float = 0.014, arm_length: float = 0.024) -> float:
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


# WidowX-250 6DOF, wx250s.urdf.xacro: base_link -> waist .. wrist_rotate -> gripper_link; then fixed joints
# ee_arm (0.043), gripper_bar (0), ee_bar (0.023), ee_gripper (0.027575) -> ee_gripper_link.
# IDs / shadows from config/wx250s.yaml, models from the Trossen spec page.
WX250S = VendorArm(
    config="wx250s.toml",
    joints=(
        VendorJoint("waist", (0.0, 0.0, 0.072), ZERO, Z_AXIS, -_WX_PI, _WX_PI, math.pi, 1, "XM430-W350"),
        VendorJoint(
            "shoulder",
            (0.0, 0.0, 0.03865),
            ZERO,
            Y_AXIS,
            math.radians(-108),
            math.radians(114),
            math.pi,
            2,
            "XM430-W350",
            secondary_id=3,
        ),
        VendorJoint(
            "elbow",
            (0.04975, 0.0, 0.25),
            ZERO,
            Y_AXIS,
            math.radians(-123),
            math.radians(92),
            math.pi,
            4,
            "XM430-W350",
            secondary_id=5,
        ),
        VendorJoint("forearm_roll", (0.175, 0.0, 0.0), ZERO, X_AXIS, -_WX_PI, _WX_PI, math.pi, 6, "XM430-W350"),
        VendorJoint(
            "wrist_angle",
            (0.075, 0.0, 0.0),
            ZERO,
            Y_AXIS,
            math.radians(-100),
            math.radians(123),
            math.pi,
            7,
            "XM430-W350",
        ),
        VendorJoint("wrist_rotate", (0.065, 0.0, 0.0), ZERO, X_AXIS, -_WX_PI, _WX_PI, math.pi, 8, "XL430-W250"),
    ),
    tool_chain=(((0.043, 0.0, 0.0), ZERO), (ZERO, ZERO), ((0.023, 0.0, 0.0), ZERO), ((0.027575, 0.0, 0.0), ZERO)),
    gripper_id=9,
    gripper_model="XL430-W250",
    # finger travel 0.015 .. 0.037 m (URDF left_finger limits); horn_radius 0.014, arm_length 0.024 (yaml)
    gripper_open=_interbotix_finger_to_servo(0.037),
    gripper_closed=_interbotix_finger_to_servo(0.015),
    gripper_tol=math.radians(0.01),  # the file keeps these two derived angles to 0.01 deg
)

# mr_descriptions.py, class wx250s: home pose of ee_gripper_link in base_link, and the space-frame screw axes
# (one row per joint: omega, v).
WX250S_M = np.array(
    [
        [1.0, 0.0, 0.0, 0.458325],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.36065],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
WX250S_SLIST = np.array(
    [
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, -0.11065, 0.0, 0.0],
        [0.0, 1.0, 0.0, -0.36065, 0.0, 0.04975],
        [1.0, 0.0, 0.0, 0.0, 0.36065, 0.0],
        [0.0, 1.0, 0.0, -0.36065, 0.0, 0.29975],
        [1.0, 0.0, 0.0, 0.0, 0.36065, 0.0],
    ]
)

# config/wx250s.yaml Min/Max_Position_Limit (ticks, 2048 = 0 rad, 4096 per turn) of the limited joints.
WX250S_TICK_LIMITS = {"shoulder": (819, 3345), "elbow": (648, 3094), "wrist_angle": (910, 3447)}

VENDOR_ARMS = {"open_manipulator_x": OPEN_MANIPULATOR_X, "wx250s": WX250S}


# --------------------------------------------------------------------------------------------------------------
# Independent vendor forward kinematics (numpy only)
# --------------------------------------------------------------------------------------------------------------


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """exp([axis] angle) for a unit axis."""
    K = _hat(axis)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _urdf_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    roll, pitch, yaw = rpy
    ex, ey, ez = (np.array(v) for v in (X_AXIS, Y_AXIS, Z_AXIS))
    return _rodrigues(ez, yaw) @ _rodrigues(ey, pitch) @ _rodrigues(ex, roll)


def _homogeneous(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def urdf_chain(vendor: VendorArm, q: np.ndarray) -> list[np.ndarray]:
    """World poses of each joint frame (after its origin, before its rotation), then the tool pose."""
    T = np.eye(4)
    frames = []
    for joint, qi in zip(vendor.joints, q):
        T = T @ _homogeneous(_urdf_rpy(joint.rpy), joint.xyz)
        frames.append(T.copy())
        axis = np.array(joint.axis) / np.linalg.norm(joint.axis)
        T = T @ _homogeneous(_rodrigues(axis, float(qi)), ZERO)
    for xyz, rpy in vendor.tool_chain:
        T = T @ _homogeneous(_urdf_rpy(rpy), xyz)
    frames.append(T)
    return frames


def urdf_fk(vendor: VendorArm, q: np.ndarray) -> np.ndarray:
    return urdf_chain(vendor, q)[-1]


def poe_fk(M: np.ndarray, slist: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Space-frame product of exponentials e^[S1]q1 ... e^[Sn]qn M (unit-omega screws)."""
    T = np.eye(4)
    for screw, theta in zip(slist, q):
        w, v = screw[:3], screw[3:]
        W = _hat(w)
        R = _rodrigues(w, float(theta))
        G = theta * np.eye(3) + (1.0 - math.cos(theta)) * W + (theta - math.sin(theta)) * (W @ W)
        T = T @ _homogeneous(R, G @ v)
    return T @ M


def _random_in_limits(vendor: VendorArm, seed: int, n: int = N_RANDOM) -> np.ndarray:
    lower = np.array([j.lower for j in vendor.joints])
    upper = np.array([j.upper for j in vendor.joints])
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, len(vendor.joints)))


# --------------------------------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=sorted(VENDOR_ARMS))
def case(request):
    vendor = VENDOR_ARMS[request.param]
    return vendor, armctl.load_arm(CONFIGS / vendor.config)


def test_vendor_data_is_self_consistent():
    """The Interbotix PoE description and the Interbotix URDF chain agree (guards against typos above)."""
    np.testing.assert_allclose(urdf_fk(WX250S, np.zeros(6)), WX250S_M, atol=1e-12)
    for q in _random_in_limits(WX250S, seed=7):
        np.testing.assert_allclose(poe_fk(WX250S_M, WX250S_SLIST, q), urdf_fk(WX250S, q), rtol=0, atol=1e-12)
    # the tick limits in the yaml are the URDF degree limits, rounded to whole ticks
    by_name = {j.name: j for j in WX250S.joints}
    for name, (lo_tick, hi_tick) in WX250S_TICK_LIMITS.items():
        for tick, limit in ((lo_tick, by_name[name].lower), (hi_tick, by_name[name].upper)):
            assert abs((tick - 2048) * 2 * math.pi / 4096 - limit) < 2 * math.pi / 4096


def test_names_and_size(case):
    vendor, arm = case
    assert arm.n == len(vendor.joints)
    assert arm.joint_names == tuple(j.name for j in vendor.joints)


def test_zero_pose_is_vendor_zero_pose(case):
    vendor, arm = case
    q0 = np.zeros(arm.n)
    np.testing.assert_allclose(arm.fk(q0), urdf_fk(vendor, q0), rtol=0, atol=TOL)


def test_wx250s_zero_pose_is_mr_home_configuration():
    arm = armctl.load_arm(CONFIGS / WX250S.config)
    np.testing.assert_allclose(arm.fk(np.zeros(arm.n)), WX250S_M, rtol=0, atol=TOL)


def test_fk_matches_vendor_at_random_in_limit_poses(case):
    vendor, arm = case
    Q = _random_in_limits(vendor, seed=2024)
    worst = 0.0
    for q in Q:
        worst = max(worst, float(np.abs(arm.fk(q) - urdf_fk(vendor, q)).max()))
    assert worst < TOL, f"max |fk - vendor| = {worst:.3e}"


def test_batched_fk_matches_vendor(case):
    vendor, arm = case
    Q = _random_in_limits(vendor, seed=99, n=50)
    expected = np.stack([urdf_fk(vendor, q) for q in Q])
    got = arm.fk(Q)
    assert got.shape == (len(Q), 4, 4)
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)


def test_wx250s_fk_matches_product_of_exponentials():
    arm = armctl.load_arm(CONFIGS / WX250S.config)
    for q in _random_in_limits(WX250S, seed=31):
        np.testing.assert_allclose(arm.fk(q), poe_fk(WX250S_M, WX250S_SLIST, q), rtol=0, atol=TOL)


def test_dh_axes_are_the_vendor_axes(case):
    """Each DH joint turns about the vendor's joint line, in the vendor's positive sense."""
    vendor, arm = case
    standard = arm.convention == armctl.DHConvention.STANDARD
    for q in _random_in_limits(vendor, seed=5, n=20):
        frames = arm.fk_all(q)  # world->base, link frames 1..n, tool
        vendor_frames = urdf_chain(vendor, q)
        for k, joint in enumerate(vendor.joints):
            dh_frame = frames[k] if standard else frames[k + 1]  # frame holding joint k's z axis
            axis = vendor_frames[k][:3, :3] @ (np.array(joint.axis) / np.linalg.norm(joint.axis))
            np.testing.assert_allclose(dh_frame[:3, 2], axis, rtol=0, atol=TOL)
            offset = dh_frame[:3, 3] - vendor_frames[k][:3, 3]
            np.testing.assert_allclose(np.cross(offset, axis), np.zeros(3), rtol=0, atol=TOL)
        np.testing.assert_allclose(frames[-1], arm.fk(q), rtol=0, atol=TOL)


def test_limits_match_vendor(case):
    vendor, arm = case
    np.testing.assert_allclose(arm.lower, [j.lower for j in vendor.joints], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.upper, [j.upper for j in vendor.joints], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.max_velocity, [j.velocity for j in vendor.joints], rtol=0, atol=1e-12)


def test_servos_match_vendor(case):
    vendor, arm = case
    for joint, spec in zip(arm.joints, vendor.joints):
        servo = joint.servo
        assert servo is not None, joint.name
        assert servo.id == spec.servo_id, joint.name
        assert servo.model.name == spec.servo_model, joint.name
        assert servo.zero_tick == 2048, joint.name
        assert servo.direction == 1, joint.name  # vendor Drive_Mode already maps ticks onto +q
        assert servo.secondary_id == spec.secondary_id, joint.name
    assert arm.gripper is not None
    assert arm.gripper.servo is not None
    assert arm.gripper.servo.id == vendor.gripper_id
    assert arm.gripper.servo.model.name == vendor.gripper_model
    ids = [i for j in arm.joints for i in j.servo.ids] + [arm.gripper.servo.id]
    assert len(ids) == len(set(ids))
    expected = {j.servo_id for j in vendor.joints} | {j.secondary_id for j in vendor.joints if j.secondary_id}
    assert set(ids) == expected | {vendor.gripper_id}


def test_gripper_angles_match_vendor(case):
    vendor, arm = case
    assert arm.gripper.open == pytest.approx(vendor.gripper_open, abs=vendor.gripper_tol)
    assert arm.gripper.closed == pytest.approx(vendor.gripper_closed, abs=vendor.gripper_tol)


def test_bus(case):
    _, arm = case
    assert arm.bus.baudrate == 1_000_000
    assert arm.bus.protocol == 2.0
    assert arm.bus.port == "/dev/ttyUSB0"
