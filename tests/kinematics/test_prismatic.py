"""Prismatic joints through FK, the Jacobian and IK: against hand derivations (the planar joint as two prismatic
joints and a revolute one; the rail; a rail carrying an arm in one DH table, standard and modified), central
finite differences, the textbook link-by-link product, and IK round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

import armctl
from armctl.kinematics import _ik_kernel as ik_kernel
from armctl.kinematics.chain import fk_all
from armctl.model.arm_file import parse_arm
from armctl.transforms import rotvec_from_matrix
from tests.helpers import DATA, load

L = 0.2  # m: the planar test arm's link after its revolute joint


def planar() -> armctl.Arm:
    return armctl.load_arm(DATA / "planar_xy_theta.toml")


def gantry(convention: str) -> armctl.Arm:
    """A vertical slide (z, travel 0..400 mm) carrying a two-link planar arm, in one DH table.

    Standard: A = Rz(θ)·Tz(d)·Tx(a)·Rx(α); the slide's row has d = 0.1 + q. Modified: A = Rx(α)·Tx(a)·Rz(θ)·Tz(d),
    the same geometry with each a moved to the next row. Hand derivation below (:func:`gantry_hand`).
    """
    if convention == "standard":
        rows = [
            {"name": "lift", "type": "prismatic", "a": 0.0, "d": 0.1, "lower": 0.0, "upper": 400.0},
            {"name": "shoulder", "a": 0.3, "d": 0.0, "lower": -170.0, "upper": 170.0},
            {"name": "elbow", "a": 0.25, "d": 0.0, "lower": -170.0, "upper": 170.0},
        ]
        tool = {"xyz": [0.0, 0.0, 0.0]}
    else:
        rows = [
            {"name": "lift", "type": "prismatic", "a": 0.0, "d": 0.1, "lower": 0.0, "upper": 400.0},
            {"name": "shoulder", "a": 0.0, "d": 0.0, "lower": -170.0, "upper": 170.0},
            {"name": "elbow", "a": 0.3, "d": 0.0, "lower": -170.0, "upper": 170.0},
        ]
        tool = {"xyz": [0.25, 0.0, 0.0]}
    for row in rows:
        row.update(alpha=0.0, max_velocity=100.0)
    data = {"name": f"gantry_{convention}", "dh": convention, "joints": rows, "tool": tool}
    data["base"] = {"xyz": [0.05, -0.02, 0.0], "rpy": [0.0, 0.0, 30.0]}
    return parse_arm(data)


def gantry_hand(q: np.ndarray) -> np.ndarray:
    """The gantry's tool point by hand: base (0.05, −0.02, 0) turned 30° about z; height 0.1 + lift; in the
    turned plane the two links at angles q1 and q1 + q2."""
    lift, q1, q2 = q
    c = math.radians(30.0)
    u = 0.3 * math.cos(q1) + 0.25 * math.cos(q1 + q2)
    v = 0.3 * math.sin(q1) + 0.25 * math.sin(q1 + q2)
    return np.array([0.05 + math.cos(c) * u - math.sin(c) * v, -0.02 + math.sin(c) * u + math.cos(c) * v, 0.1 + lift])


def central_jacobian(arm: armctl.Arm, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(6, n): position by central differences of fk; rotation by rotvec(R(q + h)·R(q − h)ᵀ) / 2h."""
    J = np.empty((6, arm.n))
    for i in range(arm.n):
        dq = np.zeros(arm.n)
        dq[i] = h
        Tp, Tm = arm.fk(q + dq), arm.fk(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, i] = rotvec_from_matrix(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
    return J


def interior_q(arm: armctl.Arm, rng: np.random.Generator, size: int) -> np.ndarray:
    """Random configurations at least 1 mm / 1 mrad inside the limits (room for the differences)."""
    return rng.uniform(arm.lower + 1e-3, arm.upper - 1e-3, (size, arm.n))


def test_the_planar_joint_as_two_prismatic_joints_and_a_revolute_one_matches_the_hand_derivation() -> None:
    arm = planar()
    assert arm.prismatic.tolist() == [True, True, False] and arm.units == ("mm", "mm", "deg")
    np.testing.assert_array_equal(arm.lower, [-0.5, -0.3, -math.pi])
    assert arm.home[1] == pytest.approx(0.1)  # the file's 100 mm
    rng = np.random.default_rng(0)
    Q = arm.random_q(rng, 200)
    T = arm.fk(Q)
    for q, Tq in zip(Q, T):
        x, y, theta = q
        expected = [x + L * math.cos(theta), y + L * math.sin(theta), 0.0]
        np.testing.assert_allclose(Tq[:3, 3], expected, atol=1e-15)
        c, s = math.cos(theta), math.sin(theta)
        np.testing.assert_allclose(Tq[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15)
        np.testing.assert_allclose(arm.fk(q), Tq, atol=1e-15)  # single = batched


def test_the_rail_moves_its_carriage_along_world_x_by_q_metres() -> None:
    rail = load("linear_rail")
    assert rail.prismatic.tolist() == [True] and rail.upper[0] == 1.0 and rail.max_velocity[0] == 0.04
    for q in (0.0, 0.25, 1.0):
        T = rail.fk([q])
        # base at z = 0.05, carriage plate 0.04 above the rail axis, world axes
        np.testing.assert_allclose(T[:3, 3], [q, 0.0, 0.09], atol=1e-15)
        np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
        np.testing.assert_allclose(rail.jacobian([q]), [[1.0], [0], [0], [0], [0], [0]], atol=1e-15)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_a_slide_carrying_an_arm_in_one_table_matches_the_hand_derivation(convention: str) -> None:
    arm = gantry(convention)
    rng = np.random.default_rng(1)
    for q in arm.random_q(rng, 100):
        np.testing.assert_allclose(arm.fk(q)[:3, 3], gantry_hand(q), atol=1e-14)
        np.testing.assert_allclose(fk_all(arm, q)[-1], arm.fk(q), atol=1e-14)  # the textbook product


@pytest.mark.parametrize(
    "make", [planar, lambda: load("linear_rail"), lambda: gantry("standard"), lambda: gantry("modified")]
)
def test_jacobian_equals_central_differences_and_prismatic_columns_are_z_and_zero(make) -> None:
    arm = make()
    rng = np.random.default_rng(2)
    Q = interior_q(arm, rng, 40)
    J_batch = arm.jacobian(Q)
    for q, J in zip(Q, J_batch):
        np.testing.assert_allclose(J, central_jacobian(arm, q), atol=1e-8)
        np.testing.assert_allclose(arm.jacobian(q), J, atol=1e-15)
        frames = fk_all(arm, q)
        shift = 1 if arm.convention.value == "modified" else 0
        for i in np.flatnonzero(arm.prismatic):
            np.testing.assert_allclose(J[:3, i], frames[i + shift][:3, 2], atol=1e-15)  # the slide's z axis
            assert np.all(J[3:, i] == 0.0)
        # the compiled kernel IK iterates with
        T_k, J_k = ik_kernel.chain_fk_jacobian_slides(arm.chain_constants, arm.dh_theta_offset, arm.prismatic, q)
        np.testing.assert_allclose(T_k, arm.fk(q), atol=1e-15)
        np.testing.assert_allclose(J_k, J, atol=1e-15)


def test_ik_round_trips_on_the_planar_joint_position_and_yaw() -> None:
    arm = planar()
    mask = [1, 1, 0, 0, 0, 1]  # x, y and the yaw it can choose
    rng = np.random.default_rng(3)
    truths = arm.random_q(rng, 30)
    goals = arm.fk(truths)
    for i, goal in enumerate(goals):
        r = arm.ik(goal, mask=mask, seed=i)
        assert r.success, r
        assert arm.within_limits(r.q)
        np.testing.assert_allclose(arm.fk(r.q), goal, atol=1e-5)
    batch = arm.ik_batch(goals, mask=mask, seed=5)
    assert batch.success.all()
    assert arm.within_limits(batch.q).all()


def test_ik_round_trips_on_the_gantry_and_never_wraps_a_length() -> None:
    arm = gantry("modified")
    rng = np.random.default_rng(4)
    for i, truth in enumerate(arm.random_q(rng, 30)):
        goal = arm.fk(truth)
        r = arm.ik(goal, q0=arm.home, seed=i)  # position only (3 joints)
        assert r.success, r
        assert arm.within_limits(r.q)
        # the height is set by the slide alone: the answer's lift is the truth's (no 2π-shifted length)
        assert r.q[0] == pytest.approx(truth[0], abs=1e-6)


def test_a_goal_beyond_the_rail_end_is_a_result_at_the_limit_not_a_wrapped_length() -> None:
    rail = load("linear_rail")
    goal = rail.fk([1.0])
    goal[0, 3] += 0.3  # 300 mm past the end of the travel
    r = rail.ik(goal, seed=0)
    assert not r.success
    assert r.status is armctl.IKStatus.JOINT_LIMITS
    assert r.q[0] == 1.0
    assert r.pos_err == pytest.approx(0.3, abs=1e-9)
    # and one inside is reached exactly, from either end
    for q0 in (0.0, 1.0):
        r = rail.ik(rail.fk([0.6180]), q0=[q0], seed=0)
        assert r.success and r.q[0] == pytest.approx(0.618, abs=1e-6)  # pos_tol


def test_reach_counts_the_slide_at_its_farther_limit() -> None:
    arm = gantry("standard")
    assert arm.reach == pytest.approx(0.3 + 0.25 + 0.1 + 0.4)
    assert load("linear_rail").reach == pytest.approx(1.0 + 0.04)
