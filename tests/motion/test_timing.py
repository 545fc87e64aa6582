"""Time-optimal timing (TOPP-RA), checked against references armctl does not compute: the analytic bang-bang
minimum time of rest-to-rest moves, the invariance of the optimum under re-parameterising the same geometry,
bounds every feasible timing must respect, and armctl's independent checks of a result (the trajectory limits
and a dry run of the safety gate)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.errors import PlanningError
from armctl.model.workspace import Workspace
from armctl.motion.joint_path import JointPath
from armctl.motion.planning import JERK_WINDOW, joint_move
from armctl.motion.timing import (
    arm_limits,
    joint_line,
    joint_line_duration,
    parameterize,
    time_optimal,
)
from armctl.motion.trajectory import Trajectory, limit_usage, retime
from tests.helpers import CONTROL_DT, ENCODER_TICK, assert_feasible, load

# timing alone: the random lines and moves here may pass through the table, which the gate (dry run included)
# would stop them at
ARM = dataclasses.replace(load("wx250s"), workspace=Workspace())
OMX = dataclasses.replace(load("open_manipulator_x"), workspace=Workspace())
DT = CONTROL_DT
V, A = arm_limits(ARM)
TICK = ENCODER_TICK


def bang_bang(distance: float, v: float, a: float) -> float:
    """The textbook minimum rest-to-rest time of one joint: a triangle below v²/a, else a trapezoid."""
    d = abs(distance)
    return 2.0 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a


def line_samples(q0, q1, count: int = 60, warp=lambda u: u) -> tuple[np.ndarray, np.ndarray]:
    u = warp(np.linspace(0.0, 1.0, count))
    return np.asarray(q0) + u[:, None] * (np.asarray(q1) - np.asarray(q0)), u


# ------------------------------------------------------------------------------------ analytic minimum times


@pytest.mark.parametrize("distance", [0.05, 0.3, 0.9, 2.0, 4.0])  # triangles (short) and trapezoids (long)
def test_single_joint_move_takes_the_bang_bang_minimum_time(distance: float) -> None:
    q0, q1 = ARM.home.copy(), ARM.home.copy()
    q1[0] += distance
    reference = bang_bang(distance, V[0], A[0])
    assert joint_line_duration(q1 - q0, V, A) == pytest.approx(reference, rel=1e-12)
    assert parameterize(JointPath.line(q0, q1), V, A).duration == pytest.approx(reference, rel=1e-3)
    plan = joint_line(q0, q1, V, A, dt=DT)
    assert reference <= plan.duration < reference + DT + 1e-9  # whole ticks
    # sampled at a tick finer than any rounding: the peak speed and acceleration are the limits themselves
    fine = joint_line(q0, q1, V, A, dt=1e-4)
    speed = np.abs(np.diff(fine.q[:, 0])) / 1e-4
    assert speed.max() == pytest.approx(min(V[0], math.sqrt(A[0] * distance)), rel=1e-3)


def test_multi_joint_line_takes_the_slowest_joints_bang_bang_time() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = rng.uniform(ARM.lower * 0.8, ARM.upper * 0.8)
        q1 = rng.uniform(ARM.lower * 0.8, ARM.upper * 0.8)
        per_joint = [bang_bang(d, v, a) for d, v, a in zip(q1 - q0, V, A)]
        # equal limits: the joint that moves farthest binds both speed and acceleration
        assert joint_line_duration(q1 - q0, V, A) == pytest.approx(max(per_joint), rel=1e-12)
        samples, u = line_samples(q0, q1)
        assert parameterize(JointPath.from_samples(samples, u), V, A).duration == pytest.approx(
            max(per_joint), rel=2e-3
        )
        assert_feasible(ARM, joint_line(q0, q1, V, A, dt=DT))


def test_a_line_whose_joints_bind_different_limits_is_no_faster_than_any_joint_and_matches_toppra() -> None:
    v, a = np.array([1.0, 4.0]), np.array([20.0, 2.0])  # joint 1 speed-bound, joint 2 acceleration-bound
    q0, q1 = np.zeros(2), np.array([1.5, 0.6])
    best = joint_line_duration(q1 - q0, v, a)
    assert best >= max(bang_bang(d, vj, aj) for d, vj, aj in zip(q1 - q0, v, a)) - 1e-12
    assert parameterize(JointPath.line(q0, q1), v, a).duration == pytest.approx(best, rel=1e-3)


def test_the_optimum_does_not_depend_on_how_the_same_line_is_parameterised() -> None:
    q0, q1 = ARM.home, ARM.home + np.array([0.8, -0.4, 0.3, 0.0, 0.5, -0.2])
    reference = joint_line_duration(q1 - q0, V, A)
    for warp in (
        lambda u: u**2,
        lambda u: 0.5 - 0.5 * np.cos(np.pi * u),
        lambda u: u + 0.3 * np.sin(2 * np.pi * u) / 6,
    ):
        samples, u = line_samples(q0, q1, 80, warp)
        s = np.linspace(0.0, 1.0, len(u))  # the same points, their own (non-uniform) parameter
        path = JointPath.from_samples(samples, s)
        # TOPP-RA's discretisation error shrinks as 1/gridpoints
        coarse = parameterize(path, V, A, gridpoints=np.linspace(0.0, 1.0, 200)).duration
        fine = parameterize(path, V, A, gridpoints=np.linspace(0.0, 1.0, 3200)).duration
        assert reference <= fine <= coarse < reference * 1.025 and fine == pytest.approx(reference, rel=2e-3)
        plan = time_optimal(samples, V, A, dt=DT, s=s)  # refined to a few gridpoints per tick
        assert reference <= plan.duration < reference * 1.015 + DT


def test_a_path_that_turns_back_stops_at_the_turn() -> None:
    q0, q1 = ARM.home, ARM.home + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    there, _ = line_samples(q0, q1, 61)
    path = np.vstack([there, there[-2::-1]])
    reference = 2.0 * joint_line_duration(q1 - q0, V, A)
    plan = time_optimal(path, V, A, dt=DT, s=np.arange(len(path), dtype=float))
    assert plan.duration == pytest.approx(reference, rel=0.02)
    assert_feasible(ARM, plan)


def test_joint_line_given_a_duration_stretches_and_refuses_one_too_short() -> None:
    q0, q1 = ARM.home, ARM.home + 0.5
    best = joint_line_duration(q1 - q0, V, A)
    plan = joint_line(q0, q1, V, A, dt=DT, duration=2.0 * best)
    assert plan.duration == pytest.approx(2.0 * best, abs=DT)
    assert limit_usage(ARM, plan) == pytest.approx(0.5, abs=0.01)  # speeds ÷ 2, accelerations ÷ 4
    with pytest.raises(PlanningError, match="too fast"):
        joint_line(q0, q1, V, A, dt=DT, duration=0.9 * best)
    still = joint_line(q0, q0, V, A, dt=DT, min_duration=0.1)
    assert still.duration == pytest.approx(0.1) and np.all(still.q == q0)


def test_a_sampled_path_given_a_duration_stretches_and_refuses_one_too_short() -> None:
    samples, u = line_samples(ARM.home, ARM.home + 0.5, 40)
    best = time_optimal(samples, V, A, dt=DT, s=u)
    slow = time_optimal(samples, V, A, dt=DT, s=u, duration=3.0 * best.duration)
    assert slow.duration == pytest.approx(3.0 * best.duration, abs=DT)
    assert limit_usage(ARM, slow) == pytest.approx(limit_usage(ARM, best) / 3.0, rel=0.02)
    assert time_optimal(samples, V, A, dt=DT, s=u, min_duration=0.1).duration == best.duration
    with pytest.raises(PlanningError, match=r"too fast for the joint limits along this path \(it needs 0\.\d+ s\)"):
        time_optimal(samples, V, A, dt=DT, s=u, duration=0.5 * best.duration)


def test_joint_move_is_the_time_optimal_line_where_the_quintic_took_its_textbook_factor() -> None:
    # a synchronised quintic peaks at 1.875·D/T in speed and 5.77·D/T² in acceleration: acceleration-bound
    # (a short move) it took √5.77/2 = 1.20× the triangle's time; planning.joint_move is now the triangle ...
    q0 = ARM.home.copy()
    q1 = q0.copy()
    q1[1] += 0.2
    optimal = joint_line_duration(q1 - q0, V, A)
    quintic = math.sqrt(10.0 / math.sqrt(3.0) * 0.2 / A[1])
    assert quintic / optimal == pytest.approx(math.sqrt(10.0 / math.sqrt(3.0)) / 2.0, rel=1e-9)
    # ... averaged over JERK_WINDOW for a bounded jerk, which adds the window (less a tick)
    assert joint_move(ARM, q0, q1, dt=1e-4).duration == pytest.approx(optimal + JERK_WINDOW, abs=2e-4)


# ------------------------------------------------------------------------------------ paths given as samples


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1))
def test_random_paths_are_timed_within_the_limits_no_slower_than_a_uniform_retime(seed: int) -> None:
    from scipy.interpolate import CubicSpline
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    waypoints = ARM.home + rng.uniform(-0.6, 0.6, (4, ARM.n))
    u = np.linspace(0.0, 1.0, 120)
    samples = np.clip(CubicSpline(np.linspace(0, 1, 4), waypoints)(u), ARM.lower, ARM.upper)
    plan = time_optimal(samples, V, A, dt=DT, s=u, bounds=(ARM.lower, ARM.upper))
    assert_feasible(ARM, plan)
    assert np.allclose(plan.q[0], samples[0]) and np.allclose(plan.q[-1], samples[-1])
    # every joint travels at least its net displacement from rest to rest: bang-bang is a lower bound ...
    floor = max(bang_bang(d, v, a) for d, v, a in zip(samples[-1] - samples[0], V, A))
    assert plan.duration >= floor - 1e-9
    # ... and any feasible timing of the same path is an upper bound: armctl's uniform re-timing of it
    uniform = retime(ARM, Trajectory(u * 0.1, samples))
    assert plan.duration <= uniform.duration + DT
    # the result stays on the path: each sample is the path (scipy's spline through the samples) somewhere
    dense = CubicSpline(u, samples)(np.linspace(0.0, 1.0, 20001))
    spacing = np.linalg.norm(np.diff(dense, axis=0), axis=1).max()
    gap, _ = cKDTree(dense).query(plan.q)
    assert gap.max() <= spacing


def test_a_cartesian_line_from_ik_samples_is_timed_within_the_limits_and_stays_on_the_line() -> None:
    from armctl.motion.planning import line_move

    q0 = np.array([0.1, -0.3, 0.4, 0.2, 0.5, 0.1])  # away from the wrist singularity at home
    goal = ARM.fk(q0 + np.array([0.5, 0.3, -0.3, 0.2, 0.3, 0.4]))
    plan = line_move(ARM, q0, goal, dt=DT)  # IK samples of the straight line
    best = time_optimal(plan.q, V, A, dt=DT, bounds=(ARM.lower, ARM.upper))
    assert_feasible(ARM, best)
    assert best.duration <= plan.duration + DT  # line_move is itself timed by time_optimal
    p0, p1 = ARM.fk(q0)[:3, 3], goal[:3, 3]

    def off_line(q: np.ndarray) -> float:
        p = ARM.fk(q)[:, :3, 3]
        along = np.clip((p - p0) @ (p1 - p0) / np.dot(p1 - p0, p1 - p0), 0.0, 1.0)
        return float(np.linalg.norm(p - (p0 + along[:, None] * (p1 - p0)), axis=1).max())

    # the plan is averaged over JERK_WINDOW, which cuts the joint path's curves by a hair (under a millimetre
    # at the tool); timing its samples again keeps to them
    assert off_line(plan.q) < 1e-3
    assert off_line(best.q) < off_line(plan.q) + 1e-5


def test_a_path_that_cannot_be_timed_is_refused_with_the_reason() -> None:
    samples, u = line_samples(ARM.home, ARM.home + 0.5, 30)
    bad = samples.copy()
    bad[7, 2] = np.nan
    with pytest.raises(PlanningError, match=r"sample 7: joint 3 is nan"):
        time_optimal(bad, V, A, dt=DT)
    jump = samples.copy()
    jump[12:, 4] += math.radians(45.0)
    with pytest.raises(PlanningError, match=r"sample 12: joint 5 jumps 46\.\d deg"):
        time_optimal(jump, V, A, dt=DT)
