"""The compiled IK kernel against the numpy reference: FK, Jacobian, pose error, damped step, limits, restarts."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import armctl
from armctl.kinematics import _ik_kernel as ik_kernel
from armctl.kinematics import ik
from armctl.kinematics.chain import fk_and_jacobian
from tests.helpers import CONFIG_IDS, load


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


@pytest.mark.parametrize("name", CONFIG_IDS)
def test_fk_and_jacobian_match_kinematics(name: str) -> None:
    arm = load(name)
    rng = np.random.default_rng(1)
    Q = np.vstack(
        [arm.random_q(rng, 200), rng.uniform(-4 * math.pi, 4 * math.pi, (50, arm.n)), arm.home, arm.lower, arm.upper]
    )
    for q in Q:
        T, J = ik_kernel.chain_fk_jacobian_slides(arm.chain_constants, arm.dh_theta_offset, arm.prismatic, q)
        T_ref, J_ref = fk_and_jacobian(arm, q)
        np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-12)


def test_pose_error_matches_numpy_on_random_poses() -> None:
    rng = np.random.default_rng(2)
    for _ in range(300):
        a = armctl.pose(rng.uniform(-1, 1, 3), rng.uniform(-math.pi, math.pi, 3))
        b = armctl.pose(rng.uniform(-1, 1, 3), rng.uniform(-math.pi, math.pi, 3))
        np.testing.assert_allclose(ik_kernel.pose_error(a, b), ik.pose_error(a, b), rtol=0, atol=1e-12)


@pytest.mark.parametrize("gap", [0.1, 0.06, 0.05, 1e-3, 1e-6, 1e-9])
def test_pose_error_near_pi_matches_numpy(gap: float) -> None:
    """Rotation errors of π − gap, on both sides of the switch to the symmetric-part axis (~174°)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        axis = rng.normal(size=3)
        T = armctl.pose(rng.uniform(-1, 1, 3), rng.uniform(-math.pi, math.pi, 3))
        goal = np.eye(4)
        goal[:3, :3] = _rotation(axis, math.pi - gap) @ T[:3, :3]
        e = ik_kernel.pose_error(goal, T)
        np.testing.assert_allclose(e, ik.pose_error(goal, T), rtol=0, atol=1e-12)
        np.testing.assert_allclose(e[3:], (math.pi - gap) * axis / np.linalg.norm(axis), rtol=0, atol=1e-9)


def test_pose_error_at_pi_is_the_half_turn_up_to_sign() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        goal = np.eye(4)
        goal[:3, :3] = _rotation(axis, math.pi)
        rotvec = ik_kernel.pose_error(goal, np.eye(4))[3:]
        assert np.linalg.norm(rotvec) == pytest.approx(math.pi, abs=1e-12)
        assert min(np.abs(rotvec - math.pi * axis).max(), np.abs(rotvec + math.pi * axis).max()) < 1e-9


def test_damped_step_solves_the_normal_equations_over_the_free_joints() -> None:
    rng = np.random.default_rng(5)
    for n in (2, 4, 6, 7):
        for lam in (1e-12, 1e-3, 10.0):
            J, e, w2 = rng.normal(size=(6, n)), rng.normal(size=6), rng.uniform(0, 2, 6)
            blocked = rng.uniform(size=n) < 0.3
            dq = np.empty(n)
            ik_kernel._damped_step_into(J, e, w2, lam, blocked, np.empty((n, n)), np.empty(n), dq)
            Jf = J * ~blocked
            H = Jf.T @ (w2[:, None] * Jf) + lam * np.eye(n)
            expected = np.linalg.solve(H, Jf.T @ (w2 * e))
            np.testing.assert_allclose(dq, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
            assert np.all(dq[blocked] == 0.0)


@pytest.mark.parametrize("name", CONFIG_IDS)
def test_projection_stays_within_limits_and_keeps_in_limit_angles(name: str) -> None:
    arm = load(name)
    rng = np.random.default_rng(6)
    out = np.empty(arm.n)
    for q in rng.uniform(-5 * math.pi, 5 * math.pi, (300, arm.n)):
        ik_kernel._project_into(arm.lower, arm.upper, arm.prismatic, q, out)
        assert arm.within_limits(out)
        turns = (out - q) / (2 * math.pi)
        moved = np.abs(turns - np.round(turns)) > 1e-9  # not a whole number of turns: clipped to a limit
        assert np.all(np.isclose(out[moved], arm.lower[moved]) | np.isclose(out[moved], arm.upper[moved]))


def test_resuming_for_restarts_gives_the_answer_of_one_call_with_every_start() -> None:
    """solve draws the restarts only after the first search fails; that must not change the answer."""
    arm = load("wx250s")
    rng = np.random.default_rng(7)
    k, n = ik_kernel, arm.n
    for i in range(20):
        goal, q0 = arm.fk(arm.random_q(rng)), arm.random_q(rng)
        r = ik.solve(arm, goal, q0=q0, seed=i, max_searches=6)
        best_q, best_e, best_J, info = np.empty(n), np.empty(6), np.empty((6, n)), np.zeros(k.INFO_SIZE)
        info[k.COST] = math.inf
        starts = np.random.default_rng(i).random((5, n))
        status = k.solve_goal(
            *ik._kernel_arrays(arm),
            goal,
            ik.default_mask(arm),
            q0,
            starts,
            *ik._options(1e-6, 1e-6, 60, 10, 6, 1e-3),
            best_q,
            best_e,
            best_J,
            info,
        )
        assert status == k.DONE
        assert np.array_equal(best_q, r.q)
        assert (int(info[k.ITERATIONS]), int(info[k.SEARCHES])) == (r.iterations, r.searches)


def test_batch_is_solve_per_goal_whatever_the_chunking(monkeypatch: pytest.MonkeyPatch) -> None:
    arm = load("open_manipulator_x")
    rng = np.random.default_rng(8)
    goals, starts = arm.fk(arm.random_q(rng, 40)), arm.random_q(rng, 40)
    whole = ik.solve_batch(arm, goals, q0=starts, seed=9)
    monkeypatch.setattr(ik, "_STARTS_PER_CHUNK", 7)  # a few goals per kernel call
    chunked = ik.solve_batch(arm, goals, q0=starts, seed=9)
    assert np.array_equal(whole.q, chunked.q) and np.array_equal(whole.iterations, chunked.iterations)
    one = ik.solve(arm, goals[0], q0=starts[0], seed=9)
    assert np.array_equal(whole.q[0], one.q) and whole[0].iterations == one.iterations


def test_importing_armctl_does_not_import_numba() -> None:
    code = "import sys, armctl, armctl.kinematics.ik, armctl.motion.planning; assert 'numba' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
