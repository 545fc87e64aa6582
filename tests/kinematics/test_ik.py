"""Inverse kinematics: round trips, limits, the analytic two-link solution, unreachable goals, batching."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import armctl
from armctl import parse_arm
from armctl.kinematics.ik import (
    IKStatus,
    arm_task,
    default_mask,
    limit_gradient,
    null_space_step,
    pose_error,
    two_link_ik,
)
from tests.helpers import CONFIG_IDS, load

POS_TOL, ROT_TOL = 1e-5, 1e-4  # the benchmark's success criterion


def _check_result_is_honest(
    arm: armctl.Arm, goal: np.ndarray, r: armctl.kinematics.ik.IKResult, mask: np.ndarray
) -> None:
    """The returned q is within limits, and the reported errors are those of fk(q) on the masked components."""
    assert arm.within_limits(r.q)
    e = pose_error(goal, arm.fk(r.q)) * (mask > 0)
    assert r.pos_err == pytest.approx(np.linalg.norm(e[:3]), abs=1e-12)
    assert r.rot_err == pytest.approx(np.linalg.norm(e[3:]), abs=1e-12)
    assert r.success == (r.status is IKStatus.CONVERGED)
    if r.success:
        assert r.pos_err < 1e-6 and r.rot_err < 1e-6


@pytest.mark.parametrize("name", CONFIG_IDS)
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_round_trip_from_a_random_start(name: str, seed: int) -> None:
    arm = load(name)
    rng = np.random.default_rng(seed)
    q_true, q0 = arm.random_q(rng), arm.random_q(rng)
    goal = arm.fk(q_true)
    mask = default_mask(arm)
    r = arm.ik(goal, q0=q0, seed=seed)
    _check_result_is_honest(arm, goal, r, mask)


@pytest.mark.parametrize("name", CONFIG_IDS)
def test_success_rate_on_reachable_goals(name: str) -> None:
    arm = load(name)
    rng = np.random.default_rng(11)
    goals = arm.fk(arm.random_q(rng, 100))
    starts = arm.random_q(rng, 100)
    results = [arm.ik(g, q0=q0, seed=i) for i, (g, q0) in enumerate(zip(goals, starts))]
    rate = np.mean([r.success and r.pos_err < POS_TOL and r.rot_err < ROT_TOL for r in results])
    assert rate >= 0.98, f"{name}: {rate:.1%}"


def test_full_pose_on_a_four_joint_arm_when_the_goal_is_reachable() -> None:
    """A 4-joint arm reaches a full 6-D pose when that pose came from its own FK (mask all ones)."""
    arm = load("open_manipulator_x")
    rng = np.random.default_rng(12)
    ok = 0
    for i in range(30):
        goal = arm.fk(arm.random_q(rng))
        r = arm.ik(goal, q0=arm.random_q(rng), mask=np.ones(6), seed=i)
        _check_result_is_honest(arm, goal, r, np.ones(6))
        ok += r.success
    assert ok >= 28


def test_numeric_ik_agrees_with_the_analytic_two_link_solution() -> None:
    arm = load("planar_2link")
    rng = np.random.default_rng(13)
    for _ in range(60):
        radius, angle = rng.uniform(0.05, 1.98), rng.uniform(-math.pi, math.pi)
        x, y = radius * math.cos(angle), radius * math.sin(angle)
        branches = two_link_ik(1.0, 1.0, x, y)
        assert len(branches) == 2
        for q1, q2 in branches:  # each analytic branch reaches the point
            assert arm.fk([q1, q2])[:2, 3] == pytest.approx([x, y], abs=1e-12)
        r = arm.ik(armctl.pose([x, y, 0.0]), q0=arm.random_q(rng), seed=0)
        assert r.success
        wrapped = [np.angle(np.exp(1j * (r.q - np.array(b)))) for b in branches]
        assert min(np.abs(w).max() for w in wrapped) < 1e-5, (r.q, branches)


def test_two_link_ik_edge_cases() -> None:
    assert two_link_ik(1.0, 1.0, 2.5, 0.0) == []  # out of reach
    assert two_link_ik(1.0, 0.5, 0.2, 0.0) == []  # inside the inner hole |l1 - l2|
    ((q1, q2),) = two_link_ik(1.0, 1.0, 2.0, 0.0)  # fully stretched: one solution
    assert (q1, q2) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_unreachable_goal_is_a_result_not_an_exception() -> None:
    arm = load("wx250s")
    goal = armctl.pose([2.0, 0.0, 0.3])
    r = arm.ik(goal, seed=0)
    assert not r.success and r.status is IKStatus.UNREACHABLE
    assert arm.within_limits(r.q)
    reach = np.linalg.norm(arm.fk(r.q)[:3, 3] - goal[:3, 3])
    assert r.pos_err == pytest.approx(reach) and r.pos_err > 1.0


def test_goal_reachable_only_beyond_the_limits_reports_joint_limits() -> None:
    joints = [
        {"name": "shoulder", "a": 1.0, "alpha": 0.0, "d": 0.0, "lower": -180.0, "upper": 180.0, "max_velocity": 90.0},
        {"name": "elbow", "a": 1.0, "alpha": 0.0, "d": 0.0, "lower": 0.0, "upper": 60.0, "max_velocity": 90.0},
    ]
    arm = parse_arm({"name": "stiff_elbow", "dh": "standard", "joints": joints})
    goal = armctl.pose([1.0, 0.0, 0.0])  # needs |elbow| = 120°
    r = arm.ik(goal, seed=1)
    assert not r.success and r.status is IKStatus.JOINT_LIMITS
    assert arm.within_limits(r.q) and r.q[1] == pytest.approx(math.radians(60.0))


def test_same_seed_same_answer_and_warm_start_is_quick() -> None:
    arm = load("wx250s")
    rng = np.random.default_rng(14)
    q_true = arm.random_q(rng)
    goal = arm.fk(q_true)
    a, b = arm.ik(goal, q0=arm.home, seed=5), arm.ik(goal, q0=arm.home, seed=5)
    assert np.array_equal(a.q, b.q) and a.iterations == b.iterations
    near = np.clip(q_true + np.radians(rng.uniform(-1, 1, arm.n)), arm.lower, arm.upper)
    warm = arm.ik(goal, q0=near)
    assert warm.success and warm.iterations <= 5 and warm.searches == 1
    assert np.abs(warm.q - q_true).max() < 1e-4  # the nearest solution, not another branch


def test_batched_ik_is_honest_and_as_successful() -> None:
    arm = load("wx250s")
    rng = np.random.default_rng(15)
    goals, starts = arm.fk(arm.random_q(rng, 200)), arm.random_q(rng, 200)
    rb = arm.ik_batch(goals, q0=starts, seed=3)
    assert rb.q.shape == (200, 6) and len(rb) == 200
    assert arm.within_limits(rb.q).all()
    e = pose_error(goals, arm.fk(rb.q))
    assert rb.pos_err == pytest.approx(np.linalg.norm(e[:, :3], axis=1), abs=1e-12)
    assert rb.rot_err == pytest.approx(np.linalg.norm(e[:, 3:], axis=1), abs=1e-12)
    assert rb.success.mean() >= 0.98
    assert all((s is IKStatus.CONVERGED) == ok for s, ok in zip(rb.status, rb.success))
    assert rb[0].q == pytest.approx(rb.q[0])
    unreachable = arm.ik_batch(np.stack([armctl.pose([3.0, 0, 0])] * 3), seed=0)
    assert not unreachable.success.any() and arm.within_limits(unreachable.q).all()


def test_bad_mask_and_goal_are_usage_errors() -> None:
    arm = load("wx250s")
    with pytest.raises(ValueError, match="mask"):
        arm.ik(np.eye(4), mask=[1, 1, 1])
    with pytest.raises(ValueError, match="mask"):
        arm.ik(np.eye(4), mask=np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        arm.ik(np.full((4, 4), np.nan))


# ------------------------------------------------------------------------------------ the arm's task


@pytest.mark.parametrize(
    ("name", "components"),
    [
        ("wx250s", ("x", "y", "z", "roll", "pitch", "yaw")),
        ("open_manipulator_x", ("x", "y", "z", "pitch")),  # a vertical waist carrying a planar wrist
        ("planar_2link", ("x", "y")),
        ("textbook_planar_abc", ("x", "y", "yaw")),
    ],
)
def test_each_arm_states_the_task_components_it_controls(name: str, components: tuple[str, ...]) -> None:
    task = arm_task(load(name))
    assert task.components == components
    assert task.full == (len(components) == 6)


def test_the_om_x_tool_orientation_is_its_pitch_with_the_yaw_set_by_the_position() -> None:
    # hand derivation: joints 2-4 turn about one horizontal axis, so R = Rz(q1)·Ry(q2 + q3 + q4) and the tool
    # stays in the vertical plane through the waist axis, which stands at the base's (x, y)
    arm = load("open_manipulator_x")
    for q in arm.random_q(np.random.default_rng(3), 20):
        T = arm.fk(q)
        R = armctl.transforms.rpy_to_matrix([0.0, q[1] + q[2] + q[3], q[0]])
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
        offset = T[:2, 3] - arm.base[:2, 3]
        assert abs(offset[0] * math.sin(q[0]) - offset[1] * math.cos(q[0])) < 1e-12


# ----------------------------------------------------------------------- the null-space secondary task


@pytest.mark.parametrize("name", ["wx250s", "open_manipulator_x"])
def test_a_null_space_step_leaves_the_primary_task_unchanged(name: str) -> None:
    arm = load(name)
    rng = np.random.default_rng(5)
    position = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    for q in arm.random_q(rng, 20):
        J = arm.jacobian(q)
        step = null_space_step(J, position, rng.normal(size=arm.n))
        assert np.abs(J[:3] @ step).max() < 1e-9  # the tool point does not move, to first order
        # a finite step along it: the position changes only to second order
        h = 1e-4 * step / max(float(np.linalg.norm(step)), 1e-300)
        assert np.linalg.norm(arm.fk(q + h)[:3, 3] - arm.fk(q)[:3, 3]) < 1e-6 * 1e-2


def test_the_limit_gradient_points_away_from_the_limits_and_is_zero_in_the_middle() -> None:
    arm = load("open_manipulator_x")
    middle = 0.5 * (arm.lower + arm.upper)
    assert np.all(limit_gradient(arm, middle) == 0.0)
    near_upper = middle.copy()
    near_upper[3] = arm.upper[3] - 0.01
    g = limit_gradient(arm, near_upper)
    assert g[3] < 0.0 and np.all(np.delete(g, 3) == 0.0)
