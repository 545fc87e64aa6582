"""Local re-timing of timed paths and the smoothing of measured samples, checked against scipy's smoothing spline,
tick-quantised plans whose true usage is known, and armctl's independent checks of a result (the trajectory
limits and a dry run of the safety gate)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from armctl.edit.path_edit import gate_dry_run
from armctl.errors import PlanningError, TrajectoryError
from armctl.model.arm import Arm
from armctl.model.workspace import Workspace
from armctl.motion.joint_path import JointPath, _Smoother
from armctl.motion.planning import joint_move, quintic
from armctl.motion.retiming import measurement_tolerance, retime_local, retime_measured
from armctl.motion.timing import arm_limits, tick_usage
from armctl.motion.trajectory import Trajectory, limit_usage, retime
from tests.helpers import CONTROL_DT, ENCODER_TICK, assert_feasible, load

ARM = load("wx250s")
OMX = load("open_manipulator_x")
DT, TICK = CONTROL_DT, ENCODER_TICK
V, A = arm_limits(ARM)


def test_a_path_with_a_jump_is_refused_naming_the_file_sample_and_joint() -> None:
    t = np.arange(30) * DT
    q = ARM.home + np.outer(t, np.full(ARM.n, 0.5))
    q[12:, 4] += math.radians(45.0)
    with pytest.raises(TrajectoryError, match=r"rec\.csv: sample 12: joint 5 jumps 45\.\d deg"):
        retime_local(Trajectory(t, q), V, A, source="rec.csv")


def bumped(t: np.ndarray, amplitude: float) -> np.ndarray:
    """A slow wave within the limits, joint 3 with a short bump at t = 2 s of ``amplitude`` rad."""
    wave = 0.3 * np.sin(np.pi * t / t[-1]) ** 2
    q = ARM.home + wave[:, None] * np.linspace(0.5, 1.0, ARM.n)
    q[:, 2] += amplitude * np.exp(-(((t - 2.0) / 0.06) ** 2))
    return q


def test_a_trajectory_within_the_limits_is_unchanged() -> None:
    t = np.arange(0.0, 4.0 + 1e-9, DT)
    original = Trajectory(t, bumped(t, 0.0))
    assert limit_usage(ARM, original) < 1.0
    result = retime_local(original, V, A, tolerance=measurement_tolerance(ARM))
    assert result.trajectory is original and result.factor == 1.0 and not result.slowed
    assert result.summary() == "timing unchanged"


def test_one_too_fast_bump_is_slowed_only_around_it_and_nowhere_faster() -> None:
    t = np.arange(0.0, 4.0 + 1e-9, DT)
    original = Trajectory(t, bumped(t, 0.1))
    uniform = retime(ARM, original).duration / original.duration
    result = retime_local(original, V, A, bounds=(ARM.lower, ARM.upper))
    assert_feasible(ARM, result.trajectory)
    assert 1.0 < result.factor < 1.15 < uniform  # uniform: about 2.5×
    (stretch,) = result.slowed
    assert 1.7 < stretch.start < 2.0 < stretch.end < 2.3
    assert "% slower" in result.summary() and f"{stretch.start:.2f}–{stretch.end:.2f} s" in result.summary()
    # before the bump the original timing is kept sample for sample (TOPP-RA keeps path speeds a hair, 5e-5,
    # under their bound); after it, delayed by what was added
    before = t < stretch.start - 0.02
    assert np.abs(result.trajectory.q[: before.sum()] - original.q[before]).max() < 1e-6
    timing = result.timing
    assert timing is not None
    reached = float(np.interp(3.0, timing.s, timing.t))  # when the re-timed path is where the original was at 3 s
    assert reached - 3.0 == pytest.approx(stretch.added, abs=1e-3)
    assert np.abs(result.trajectory.sample(reached)[0] - original.sample(3.0)[0]).max() < 1e-4
    # monotone: every point of the path is reached no earlier than it was
    assert np.all(timing.t >= timing.s - timing.s[0] - 1e-9)


def test_local_retime_carries_the_gripper_along_the_path() -> None:
    t = np.arange(0.0, 4.0 + 1e-9, DT)
    gripper = np.interp(t, [0.0, 1.9, 2.1, 4.0], [0.1, 0.1, 0.6, 0.6])
    result = retime_local(Trajectory(t, bumped(t, 0.1), gripper), V, A)
    g = result.trajectory.gripper
    assert g is not None and g[0] == pytest.approx(0.1) and g[-1] == pytest.approx(0.6)
    assert np.all(np.diff(g) >= -1e-12)  # the same monotone opening, only slower


def test_a_trajectory_that_starts_moving_is_brought_up_from_rest() -> None:
    t = np.arange(0.0, 2.0 + 1e-9, DT)
    moving = Trajectory(t, ARM.home + (t[:, None] - 1.0) * np.eye(ARM.n)[0])  # 1 rad/s from the first sample
    assert limit_usage(ARM, moving) < 1.0  # within the limits between its samples ...
    with pytest.raises(PlanningError, match="safety gate would limit"):
        gate_dry_run(ARM, moving)  # ... but not from rest to rest
    result = retime_local(moving, V, A)
    assert_feasible(ARM, result.trajectory)
    assert result.slowed[0].start == pytest.approx(0.0) and result.slowed[-1].end == pytest.approx(2.0)


# ------------------------------------------------------------------------------------ measured samples


def test_the_smoother_is_scipys_smoothing_spline() -> None:
    from scipy.interpolate import make_smoothing_spline

    rng = np.random.default_rng(5)
    u = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 60)]))
    y = np.sin(4 * u) + 0.01 * rng.normal(size=len(u))
    for weight in (1e-9, 1e-6, 1e-3):
        values, _ = _Smoother(u).fit(y, weight)
        assert values == pytest.approx(make_smoothing_spline(u, y, lam=weight)(u), abs=1e-9)


def test_measurement_tolerance_is_one_encoder_tick() -> None:
    assert measurement_tolerance(ARM) == pytest.approx(np.full(ARM.n, TICK))


def quintic_move(arm: Arm, q0: np.ndarray, q1: np.ndarray) -> Trajectory:
    """A smooth (minimum-jerk) straight joint move at its limits, as planning timed moves before TOPP-RA: the
    quintic's peak speed is 15/8·D/T and its peak acceleration 10/√3·D/T²."""
    d = np.abs(q1 - q0)
    T = max(
        np.max(15.0 / 8.0 * d / arm.max_velocity), np.max(np.sqrt(10.0 / math.sqrt(3.0) * d / arm.max_acceleration))
    )
    t = np.arange(int(math.ceil(T / DT - 1e-9)) + 1) * DT
    return Trajectory(t, q0 + quintic(t / t[-1])[:, None] * (q1 - q0))


@pytest.mark.parametrize("arm", [ARM, OMX], ids=["wx250s", "open_manipulator_x"])
@pytest.mark.parametrize("fraction", [0.1, 0.4])
def test_tick_quantised_plans_are_judged_after_smoothing_within_a_tick(arm, fraction: float) -> None:
    # a plan near its limits, read back through 4096-tick encoders: tick noise alone reads, over one control
    # tick, as 1.6-2.4x the acceleration limit; smoothed within one tick the plan's own usage shows again
    arm = dataclasses.replace(arm, workspace=Workspace())  # a joint-space sweep, not a task: no table to hit
    v, a = arm_limits(arm)
    plan = quintic_move(arm, arm.home, arm.home + fraction * (arm.upper - arm.home))
    quantised = Trajectory(plan.t, np.round(plan.q / TICK) * TICK)
    path = JointPath.from_samples(quantised.q, quantised.t, tolerance=measurement_tolerance(arm))
    smoothed = path(plan.t)
    truth = tick_usage(plan.q, DT, v, a)
    assert np.all(path.deviation <= TICK + 1e-12)
    assert tick_usage(quantised.q, DT, v, a) > 1.5 * truth
    # measured: within 0.5-4.1 % of the plan's own usage over these arms and moves (4.1 %: OM-X at 0.6 of its
    # no-load speed, a 10 % move); tick noise alone reads > 150 % (above)
    assert tick_usage(smoothed, DT, v, a) == pytest.approx(truth, rel=0.05)
    assert limit_usage(arm, Trajectory(plan.t, smoothed)) == pytest.approx(limit_usage(arm, plan), abs=0.015)
    retimed = retime_local(quantised, v, a, tolerance=measurement_tolerance(arm), bounds=(arm.lower, arm.upper))
    assert retimed.duration <= 1.02 * plan.duration + DT and retimed.max_deviation <= TICK + 1e-12
    assert_feasible(arm, retimed.trajectory)


@pytest.mark.parametrize("arm", [ARM, OMX], ids=["wx250s", "open_manipulator_x"])
def test_samples_taken_off_their_stamps_are_judged_within_their_time_uncertainty(arm) -> None:
    # a plan within its limits, each sample read up to 1.5 ms away from its stamp, then rounded to a tick: the
    # path is the plan's, so replaying it needs no slowdown beyond the few per cent of a plan at its limits
    arm = dataclasses.replace(arm, workspace=Workspace())  # a joint-space sweep, not a task: no table to hit
    v, a = arm_limits(arm)
    plan = joint_move(arm, arm.home, arm.home + 0.4 * (arm.upper - arm.home), dt=DT, speed=0.9)
    rng = np.random.default_rng(7)
    read_at = np.clip(plan.t + rng.uniform(-1.5e-3, 1.5e-3, len(plan.t)), 0.0, plan.t[-1])
    measured = np.round(np.column_stack([np.interp(read_at, plan.t, plan.q[:, j]) for j in range(arm.n)]) / TICK)
    recording = Trajectory(plan.t, measured * TICK)
    ticks_only = retime_local(recording, v, a, tolerance=measurement_tolerance(arm), bounds=(arm.lower, arm.upper))
    measured_result = retime_measured(arm, recording)
    assert measured_result.duration <= plan.duration * 1.03 + DT < ticks_only.duration
    assert_feasible(arm, measured_result.trajectory)
    speed = np.abs(np.diff(plan.q, axis=0) / DT).max(axis=0)
    assert np.all(np.abs(measured_result.trajectory.sample(1.0)[0] - plan.sample(1.0)[0]) <= TICK + 2e-3 * speed)


def test_replayed_faster_the_limits_tighten_by_the_speed() -> None:
    t = np.arange(0.0, 4.0 + 1e-9, DT)
    original = Trajectory(t, bumped(t, 0.0))
    assert retime_measured(ARM, original).trajectory is original
    speed = 1.5 / limit_usage(ARM, original)  # played this much faster, it would use 1.5× the limits
    faster = retime_measured(ARM, original, speed=speed, dt=DT * speed)
    assert 1.0 < faster.factor <= 1.5 + 0.01
    played = faster.trajectory.scaled(1.0 / speed)
    assert limit_usage(ARM, played) <= 1.0 + 1e-6
    gate_dry_run(ARM, played, dt=DT)


def test_samples_at_a_limit_are_smoothed_without_crossing_it() -> None:
    t = np.arange(0.0, 2.0 + 1e-9, DT)
    q = np.tile(ARM.home, (len(t), 1))
    q[:, 1] = np.clip(ARM.upper[1] - 0.3 + 0.6 * np.sin(np.pi * t / 2.0) ** 2, None, ARM.upper[1])  # rests on it
    q[:, 1] = np.round(q[:, 1] / TICK) * TICK
    result = retime_local(
        Trajectory(t, np.minimum(q, ARM.upper)),
        V * 0.5,
        A * 0.5,
        tolerance=measurement_tolerance(ARM),
        bounds=(ARM.lower, ARM.upper),
    )
    assert np.all(result.trajectory.q <= ARM.upper + 1e-12)
    assert result.max_deviation <= 2 * TICK + 1e-12


def test_a_prismatic_joints_measurement_tolerance_is_its_encoder_tick_in_m_said_in_mm() -> None:
    """The rail's tick is 40 mm / 4096 = 0.0098 mm (read as an angle's, 2π/4096, it was 1.5 mm). A rail move
    read back through that encoder keeps its timing, smoothed within one tick plus 2 ms at its top speed (with
    the 1.5 mm band the fit cut its ends: 17 % slower), said in mm: there is no revolute joint to say deg for."""
    from armctl.motion.retiming import MEASUREMENT_TIME_UNCERTAINTY

    rail = load("linear_rail")
    tick = 0.04 / 4096
    assert measurement_tolerance(rail).tolist() == [tick]
    assert measurement_tolerance(ARM) * 4096 / (2 * math.pi) == pytest.approx(np.ones(6), rel=1e-15)
    plan = joint_move(rail, np.array([0.5]), np.array([0.52]), dt=DT)
    top = float(np.max(np.abs(np.diff(plan.q[:, 0])) / DT))
    result = retime_measured(rail, Trajectory(plan.t, np.round(plan.q / tick) * tick))
    assert result.slowed == () and result.max_deviation == 0.0
    assert 0.0 < result.max_deviation_m <= tick + MEASUREMENT_TIME_UNCERTAINTY * top
    assert result.summary() == f"timing unchanged (smoothed within {result.max_deviation_m * 1000:.3f} mm)"
