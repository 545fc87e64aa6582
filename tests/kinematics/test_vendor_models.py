"""The shipped vendor arm descriptions reproduce the vendors' own kinematics.

The DH tables in ``hardware_configs/`` were derived by hand. :mod:`tests.kinematics.vendor_models` writes the
vendors' data down as plain numbers (URDF joint origins and axes; for the Interbotix arms also the Modern Robotics
home pose ``M`` and screw list ``Slist``; for the Koch v1.1 leader, which has no URDF, the servo axis lines measured
in the vendor's CAD assembly) and computes a vendor forward kinematics from it with nothing but numpy;
``armctl.load_arm(...).fk`` has to agree everywhere inside the joint limits (1e-9; 5e-5 m for the leader, whose
file rounds the CAD lengths to 0.01 mm). Limits, servo ids/models, the shadow servos, the gripper angles and the bus
are checked against the same data. Where every number comes from: ``hardware_configs/README.md``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import armctl
from tests.helpers import ROOT
from tests.kinematics.vendor_koch import KOCH_ARMS
from tests.kinematics.vendor_models import (
    INTERBOTIX_ARMS,
    URDF_ARMS,
    InterbotixArm,
    poe_fk,
    random_in_limits,
    urdf_chain,
    urdf_fk,
    world_axis,
)

CONFIG_DIR = ROOT / "hardware_configs"
VENDOR_ARMS = {**URDF_ARMS, **KOCH_ARMS}


@pytest.fixture(scope="module", params=sorted(VENDOR_ARMS))
def case(request):
    vendor = VENDOR_ARMS[request.param]
    return vendor, armctl.load_arm(CONFIG_DIR / vendor.config)


@pytest.fixture(scope="module", params=sorted(INTERBOTIX_ARMS))
def interbotix(request) -> tuple[InterbotixArm, armctl.Arm]:
    vendor = INTERBOTIX_ARMS[request.param]
    return vendor, armctl.load_arm(CONFIG_DIR / vendor.urdf.config)


def test_interbotix_data_is_self_consistent(interbotix):
    """The Interbotix PoE description and the Interbotix URDF chain agree (guards against typos in the data)."""
    vendor, _ = interbotix
    chain = vendor.urdf
    np.testing.assert_allclose(urdf_fk(chain, np.zeros(6)), vendor.M, atol=1e-12)
    for q in random_in_limits(chain, seed=7):
        np.testing.assert_allclose(poe_fk(vendor.M, vendor.slist, q), urdf_fk(chain, q), rtol=0, atol=1e-12)
    # the tick limits in the yaml are the URDF degree limits, rounded to whole ticks
    by_name = {j.name: j for j in chain.joints}
    for name, (lo_tick, hi_tick) in vendor.tick_limits.items():
        for tick, limit in ((lo_tick, by_name[name].lower), (hi_tick, by_name[name].upper)):
            assert abs((tick - 2048) * 2 * math.pi / 4096 - limit) < 2 * math.pi / 4096


def test_names_and_size(case):
    vendor, arm = case
    assert arm.n == len(vendor.joints)
    assert arm.joint_names == tuple(j.name for j in vendor.joints)


def test_zero_pose_is_vendor_pose(case):
    vendor, arm = case
    q0 = np.zeros(arm.n)
    np.testing.assert_allclose(arm.fk(q0), urdf_fk(vendor, q0), rtol=0, atol=vendor.fk_tol)


def test_interbotix_zero_pose_is_mr_home_configuration(interbotix):
    vendor, arm = interbotix
    np.testing.assert_allclose(arm.fk(np.zeros(arm.n)), vendor.M, rtol=0, atol=1e-9)


def test_fk_matches_vendor_at_random_in_limit_poses(case):
    vendor, arm = case
    worst = 0.0
    for q in random_in_limits(vendor, seed=2024):
        worst = max(worst, float(np.abs(arm.fk(q) - urdf_fk(vendor, q)).max()))
    assert worst < vendor.fk_tol, f"max |fk - vendor| = {worst:.3e}"


def test_batched_fk_matches_vendor(case):
    vendor, arm = case
    Q = random_in_limits(vendor, seed=99, n=50)
    expected = np.stack([urdf_fk(vendor, q) for q in Q])
    got = arm.fk(Q)
    assert got.shape == (len(Q), 4, 4)
    np.testing.assert_allclose(got, expected, rtol=0, atol=vendor.fk_tol)


def test_interbotix_fk_matches_product_of_exponentials(interbotix):
    vendor, arm = interbotix
    for q in random_in_limits(vendor.urdf, seed=31):
        np.testing.assert_allclose(arm.fk(q), poe_fk(vendor.M, vendor.slist, q), rtol=0, atol=1e-9)


def test_dh_axes_are_the_vendor_axes(case):
    """Each DH joint turns about the vendor's joint line, in the sense armctl's q gives it (the vendor axis times
    the joint's sign)."""
    vendor, arm = case
    standard = arm.convention == armctl.DHConvention.STANDARD
    for q in random_in_limits(vendor, seed=5, n=20):
        frames = arm.fk_all(q)  # world->base, link frames 1..n, tool
        vendor_frames = urdf_chain(vendor, q)
        for k in range(len(vendor.joints)):
            dh_frame = frames[k] if standard else frames[k + 1]  # frame holding joint k's z axis
            axis = world_axis(vendor, vendor_frames, k)
            np.testing.assert_allclose(dh_frame[:3, 2], axis, rtol=0, atol=vendor.axis_tol)
            offset = dh_frame[:3, 3] - vendor_frames[k][:3, 3]
            np.testing.assert_allclose(np.cross(offset, axis), np.zeros(3), rtol=0, atol=vendor.fk_tol)
        np.testing.assert_allclose(frames[-1], arm.fk(q), rtol=0, atol=1e-12)


# The OpenMANIPULATOR-X's URDF velocity limit is the XM430-W350's no-load speed, which it cannot hold under load:
# its config plans at 0.6 of it (hardware_configs/README.md; measured on the twin: 2.5 deg tracking error at the
# full limit, 0.24 deg at 0.6).
PLANNING_DERATE = {"open_manipulator_x": 0.6}


def test_limits_match_vendor(case):
    vendor, arm = case
    tol = vendor.limit_tol
    np.testing.assert_allclose(arm.lower, [j.lower for j in vendor.joints], rtol=0, atol=tol)
    np.testing.assert_allclose(arm.upper, [j.upper for j in vendor.joints], rtol=0, atol=tol)
    # a config may plan below the vendor's velocity limit, never above it; a derate is stated in its file
    derate = PLANNING_DERATE.get(arm.name, 1.0)
    np.testing.assert_allclose(arm.max_velocity, [derate * j.velocity for j in vendor.joints], rtol=1e-9, atol=tol)


def test_servos_match_vendor(case):
    vendor, arm = case
    for joint, spec in zip(arm.joints, vendor.joints):
        servo = joint.servo
        assert servo is not None, joint.name
        assert servo.id == spec.servo_id, joint.name
        assert servo.model.name == spec.servo_model, joint.name
        assert servo.zero_tick == 2048, joint.name
        assert servo.direction == 1, joint.name  # the vendor's Drive_Mode already maps ticks onto +q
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
    vendor, arm = case
    assert arm.bus.baudrate == 1_000_000
    assert arm.bus.protocol == 2.0
    assert arm.bus.port == vendor.port
