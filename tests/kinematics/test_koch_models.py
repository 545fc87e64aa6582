"""The Koch v1.1 descriptions: the follower's URDF is the vendor's CAD, q = 0 is the stated geometric pose on both
arms, and the leader's joints turn like the follower's (what LeRobot's joint-by-joint teleoperation assumes).

``test_vendor_models.py`` already holds both files' FK to the vendor chains; these tests check the choices that
chain does not show: where the data came from (the URDF against the vendor STEP assembly), what q = 0 means, and
the sense of q. Data: :mod:`tests.kinematics.vendor_models`; derivation: ``hardware_configs/README.md``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

import armctl
from tests.helpers import ROOT, hand_moved
from tests.kinematics.vendor_koch import (
    KOCH_FOLLOWER,
    KOCH_FOLLOWER_CAD_BASE,
    KOCH_FOLLOWER_CAD_GRIPPER,
    KOCH_FOLLOWER_CAD_LINES,
    KOCH_FOLLOWER_CAD_POSE_URDF,
    KOCH_FOLLOWER_GRIPPER_SIGN,
    KOCH_FOLLOWER_MOVING_JAW,
    KOCH_LEADER,
    KOCH_LEADER_CAD_LINES,
    KOCH_LEADER_CAD_ROTATION,
    KOCH_LEADER_CAD_TRIGGER,
    KOCH_LEADER_CAD_TRIGGER_CENTROID,
    KOCH_URDF_GRIPPER,
    KOCH_URDF_JOINTS,
    koch_leader_world,
)
from tests.kinematics.vendor_models import VendorArm, homogeneous, random_in_limits, rodrigues, urdf_chain, world_axis

CONFIG_DIR = ROOT / "hardware_configs"
Line = tuple[NDArray[np.float64], NDArray[np.float64]]


def _feet(a: Line, b: Line) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Feet of the common normal of two lines (for parallel lines: from a's point)."""
    (p1, u1), (p2, u2) = a, b
    n = np.cross(u1, u2)
    if np.linalg.norm(n) < 1e-9:
        d = p2 - p1
        return p1, p1 + d - u1 * (d @ u1)
    s, r, _ = np.linalg.solve(np.column_stack([u1, -u2, n]), p2 - p1)
    return p1 + s * u1, p2 + r * u2


def _urdf_lines(q_urdf: NDArray[np.float64], base: NDArray[np.float64]) -> list[Line]:
    """The follower URDF's joint lines (joint_1 .. joint_5, then the gripper hinge) with its own joint angles."""
    T, out = base.copy(), []
    for (xyz, axis), qi in zip((*KOCH_URDF_JOINTS, KOCH_URDF_GRIPPER), (*q_urdf, 0.0)):
        T = T @ homogeneous(np.eye(3), xyz)
        out.append((T[:3, 3].copy(), T[:3, :3] @ np.asarray(axis)))
        T = T @ homogeneous(rodrigues(axis, float(qi)), (0.0, 0.0, 0.0))
    return out


def _cad_line(p_mm, u) -> Line:
    return np.asarray(p_mm) / 1000.0, np.asarray(u, dtype=float)


def test_follower_urdf_reproduces_the_vendor_cad_assembly():
    """Placed where its base_link mesh sits in the vendor's STEP assembly and posed at the fitted angles, the URDF's
    joint lines are the CAD's servo horn axes (0.25 mm, 1e-4 rad), and each servo's positive sense (its horn's
    outward normal) is the URDF axis times the sign the file is built on."""
    q = np.radians(KOCH_FOLLOWER_CAD_POSE_URDF)
    urdf = _urdf_lines(q, KOCH_FOLLOWER_CAD_BASE)
    cad = [_cad_line(*line) for line in (*KOCH_FOLLOWER_CAD_LINES, KOCH_FOLLOWER_CAD_GRIPPER)]
    signs = (*(j.sign for j in KOCH_FOLLOWER.joints), KOCH_FOLLOWER_GRIPPER_SIGN)
    for (pu, uu), (pc, uc), sign in zip(urdf, cad, signs):
        np.testing.assert_allclose(sign * uu, uc, rtol=0, atol=1e-4)
        d = pu - pc
        assert np.linalg.norm(d - uc * (d @ uc)) < 2.5e-4  # the URDF line passes within 0.25 mm of the CAD's


def test_follower_cad_geometry_is_pose_free_equal_to_the_urdf():
    """Distances between consecutive axes do not depend on the pose: URDF and CAD agree to 0.01 mm."""
    urdf = _urdf_lines(np.zeros(5), np.eye(4))
    cad = [_cad_line(*line) for line in (*KOCH_FOLLOWER_CAD_LINES, KOCH_FOLLOWER_CAD_GRIPPER)]
    for lines in (urdf, cad):
        assert len(lines) == 6
    for k in range(5):
        du = np.linalg.norm(np.subtract(*_feet(urdf[k], urdf[k + 1])))
        dc = np.linalg.norm(np.subtract(*_feet(cad[k], cad[k + 1])))
        assert abs(du - dc) < 1e-5, (k, du, dc)
    # e.g. the upper arm: 109.31 mm
    assert np.linalg.norm(np.subtract(*_feet(urdf[1], urdf[2]))) == pytest.approx(math.hypot(0.0148, 0.1083), abs=1e-12)


def _lines_at(vendor: VendorArm, q: NDArray[np.float64]) -> tuple[list[Line], NDArray[np.float64]]:
    """World lines (point, positive axis) of the vendor chain at armctl's ``q``, and link 5's pose."""
    frames = urdf_chain(vendor, q)
    lines = [(frames[k][:3, 3], world_axis(vendor, frames, k)) for k in range(len(vendor.joints))]
    roll = vendor.joints[4]
    link5 = frames[4] @ homogeneous(rodrigues(roll.axis, roll.offset + roll.sign * float(q[4])), (0.0, 0.0, 0.0))
    return lines, link5


def _gripper_at(vendor: VendorArm, link5: NDArray[np.float64]) -> tuple[Line, NDArray[np.float64]]:
    """The gripper (trigger) hinge line and a point of its moving part, in the world, for link 5's pose."""
    if vendor is KOCH_FOLLOWER:
        xyz, axis = KOCH_URDF_GRIPPER
        p = link5[:3, :3] @ np.asarray(xyz) + link5[:3, 3]
        moving = link5[:3, :3] @ np.asarray(KOCH_FOLLOWER_MOVING_JAW) + link5[:3, 3]
        return (p, link5[:3, :3] @ np.asarray(axis)), moving
    # leader: the CAD lines hang on link 5, whose frame is world-aligned at the CAD pose with origin on the roll axis
    origin = koch_leader_world(KOCH_LEADER_CAD_LINES[4][0])
    to_link = lambda w: link5[:3, :3] @ (w - origin) + link5[:3, 3]  # noqa: E731
    p = to_link(koch_leader_world(KOCH_LEADER_CAD_TRIGGER[0]))
    u = link5[:3, :3] @ (KOCH_LEADER_CAD_ROTATION @ np.asarray(KOCH_LEADER_CAD_TRIGGER[1]))
    return (p, u), to_link(koch_leader_world(KOCH_LEADER_CAD_TRIGGER_CENTROID))


def test_q0_is_the_geometric_zero_pose():
    """On both arms, at q = 0: upper arm straight up, forearm straight forward (+x), wrist_roll axis along +x,
    gripper hinge vertical with the part its servo moves on the left (+y)."""
    X, Y, Z = np.eye(3)
    for vendor in (KOCH_FOLLOWER, KOCH_LEADER):
        lines, link5 = _lines_at(vendor, np.zeros(5))
        tol = 10 * vendor.axis_tol
        f2, f3 = _feet(lines[1], lines[2])
        np.testing.assert_allclose((f3 - f2) / np.linalg.norm(f3 - f2), Z, atol=tol)
        f3, f4 = _feet(lines[2], lines[3])
        np.testing.assert_allclose((f4 - f3) / np.linalg.norm(f4 - f3), X, atol=tol)
        np.testing.assert_allclose(lines[4][1], X, atol=tol)
        hinge, moving = _gripper_at(vendor, link5)
        np.testing.assert_allclose(abs(hinge[1] @ Z), 1.0, atol=tol)
        assert moving[1] - lines[4][0][1] > 0.002, vendor.config


def test_armctl_zero_is_that_pose():
    """The files' own q = 0 puts the tool where the vendor chain's geometric zero does (world x forward, z up)."""
    for vendor in (KOCH_FOLLOWER, KOCH_LEADER):
        arm = armctl.load_arm(CONFIG_DIR / vendor.config)
        T = arm.fk(np.zeros(arm.n))
        np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-6)
        assert T[0, 3] > 0.2 and 0.15 < T[2, 3] < 0.2  # reaching forward at shoulder height


def test_leader_joints_turn_like_the_followers():
    """At every pose, leader joint k turns about the same world direction as follower joint k, because LeRobot
    inverts the leader's elbow_flex (Drive_Mode 1): the leader's elbow servo faces the other way. Without that
    inversion the elbow would run backwards."""
    for q in np.vstack([np.zeros(5), random_in_limits(KOCH_FOLLOWER, seed=11, n=50)]):
        leader, _ = _lines_at(KOCH_LEADER, q)
        follower, _ = _lines_at(KOCH_FOLLOWER, q)
        for k in range(5):
            np.testing.assert_allclose(leader[k][1], follower[k][1], atol=1e-6)
    # the raw horns: the leader's elbow horn is parallel to its lift horn, the follower's antiparallel
    leader_horns = [np.asarray(u) for _, u in KOCH_LEADER_CAD_LINES]
    follower_horns = [np.asarray(u) for _, u in KOCH_FOLLOWER_CAD_LINES]
    assert leader_horns[1] @ leader_horns[2] > 0.999 and follower_horns[1] @ follower_horns[2] < -0.999


def test_only_the_followers_servos_can_hold_their_arm():
    """The leader's XL330-M077s (0.215 N·m) cannot hold its arm out against gravity; it is moved by hand with
    torque off, as LeRobot runs it. The follower's XL430-W250/XL330-M288 can hold theirs."""
    leader = armctl.load_arm(CONFIG_DIR / KOCH_LEADER.config)
    follower = armctl.load_arm(CONFIG_DIR / KOCH_FOLLOWER.config)
    assert hand_moved(leader) is not None and "shoulder_lift" in hand_moved(leader)
    assert hand_moved(follower) is None
