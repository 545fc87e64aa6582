"""The controller on the twin: every command that reaches the backend came through the gate and respects the
limits, whatever the goals, trajectories and limit sets; plans that fail move nothing; Ctrl-C stops smoothly."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import armctl
from armctl.errors import Interrupted, ParameterError, PlanningError, TrajectoryError
from armctl.motion.controller import Controller, RunReport
from armctl.motion.gate import GatedCommand
from armctl.motion.planning import joint_move
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import TrajectoryWriter, read_trajectory
from armctl.twin.backend import MujocoBackend
from tests.helpers import load


class SpyBackend(MujocoBackend):
    """The twin, keeping every command it is sent."""

    def __init__(self, arm: armctl.Arm) -> None:
        super().__init__(arm)
        self.sent: list[GatedCommand] = []

    def command_positions(self, command: GatedCommand) -> None:
        self.sent.append(command)
        super().command_positions(command)


def _narrowed(arm: armctl.Arm, rng: np.random.Generator) -> armctl.Arm:
    """The same arm with random, tighter limits (position, velocity, acceleration) around its home pose."""
    joints = []
    for j in arm.joints:
        lower = j.home - rng.uniform(0.2, 1.0) * (j.home - j.lower) - 1e-3
        upper = j.home + rng.uniform(0.2, 1.0) * (j.upper - j.home) + 1e-3
        joints.append(
            dataclasses.replace(
                j,
                lower=max(lower, j.lower),
                upper=min(upper, j.upper),
                max_velocity=j.max_velocity * rng.uniform(0.2, 1.0),
                max_acceleration=j.max_acceleration * rng.uniform(0.2, 1.0),
            )
        )
    return dataclasses.replace(arm, joints=tuple(joints))


def _assert_commands_within_limits(arm: armctl.Arm, sent: list[GatedCommand], dt: float) -> None:
    Q = np.array([c.q for c in sent])
    assert np.all(arm.lower - 1e-12 <= Q) and np.all(arm.upper + 1e-12 >= Q)
    steps = np.abs(np.diff(Q, axis=0))
    assert np.all(steps <= arm.max_velocity * dt * (1 + 1e-9) + 1e-12)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), name=st.sampled_from(["wx250s", "open_manipulator_x"]))
@example(seed=112, name="open_manipulator_x")  # the servo overshot a limit by 0.3 deg, and the replay refused
def test_nothing_outside_the_limits_reaches_the_backend(seed: int, name: str) -> None:
    rng = np.random.default_rng(seed)
    arm = _narrowed(load(name), rng)
    with SpyBackend(arm) as backend:
        controller = Controller(backend, rate_hz=100)
        first = len(backend.sent)
        for _ in range(2):  # Cartesian goals, some unreachable within these limits
            goal = arm.fk(rng.uniform(arm.lower - 0.3, arm.upper + 0.3))
            try:
                controller.move_to(goal, path=str(rng.choice(["line", "joint"])), mask=[1, 1, 1, 0, 0, 0])
            except PlanningError:
                pass
        # a raw stream that is far too fast and partly beyond the limits, straight through the gate
        wild = rng.uniform(arm.lower - 1.0, arm.upper + 1.0, size=(40, arm.n))
        for q in np.repeat(wild, 3, axis=0):
            controller.tick(q)
        # a replay whose samples are within the limits
        t = np.arange(30) * 0.05
        q = np.clip(arm.home + 0.2 * np.sin(t)[:, None], arm.lower, arm.upper)
        try:
            controller.replay(Trajectory(t, q))
        except TrajectoryError:
            pass  # too fast for these limits: refused before anything moved
        assert all(isinstance(c, GatedCommand) for c in backend.sent)
        _assert_commands_within_limits(arm, backend.sent[first:], controller.dt)


def test_a_plan_that_fails_sends_nothing() -> None:
    arm = load("wx250s")
    with SpyBackend(arm) as backend:
        controller = Controller(backend)
        with pytest.raises(PlanningError, match="not reachable"):
            controller.move_to(armctl.pose([1.5, 0.0, 0.2]))
        with pytest.raises(PlanningError):
            controller.move_to(armctl.pose([0.2, 0.0, 0.05], [0.0, math.pi, 0.0]), duration=0.01)
        assert backend.sent == []


def test_a_rate_speed_or_margin_out_of_range_is_a_parameter_error_before_anything_moves() -> None:
    arm = load("open_manipulator_x")
    with SpyBackend(arm) as backend:
        for options, word in (({"rate_hz": 0.0}, "rate"), ({"speed": 1.5}, "speed"), ({"margin": 10.0}, "margin")):
            with pytest.raises(ParameterError, match=word):
                Controller(backend, **options)
        with pytest.raises(ParameterError, match="speed must be positive"):
            Controller(backend).replay(joint_move(arm, arm.home, arm.home, dt=0.01), speed=0.0)
        assert backend.sent == []


def test_ctrl_c_brings_the_arm_to_rest_within_the_limits() -> None:
    arm = load("open_manipulator_x")
    with SpyBackend(arm) as backend:
        controller = Controller(backend)
        goal_q = np.clip(arm.home + np.radians([60, 30, -30, 40]), arm.lower, arm.upper)
        plan = armctl.motion.planning.joint_move(arm, controller.q, goal_q, dt=controller.dt)
        ticks = {"n": 0}

        def interrupt(_: float) -> None:
            ticks["n"] += 1
            if ticks["n"] == len(plan.t) // 2:
                raise KeyboardInterrupt

        with pytest.raises(Interrupted):
            controller.follow(plan, progress=interrupt)
        Q = np.array([c.q for c in backend.sent])
        v = np.diff(Q, axis=0) / controller.dt
        a = np.diff(v, axis=0) / controller.dt
        assert np.all(np.abs(a) <= arm.max_acceleration * (1 + 1e-6) + 1e-6)  # braked, not slammed
        assert np.all(np.abs(v[-1]) < 1e-9)  # at rest
        assert np.abs(Q[-1] - goal_q).max() > math.radians(5)  # stopped on the way, not at the goal


def test_a_margin_keeps_plans_and_commands_inside_the_limits() -> None:
    arm = load("open_manipulator_x")
    margin = math.radians(10.0)
    with SpyBackend(arm) as backend:
        controller = Controller(backend, margin=margin)
        # a position goal first found with the wrist 3° from its limit: the redundant wrist lets the plan keep
        # the margin, and what was planned within it is sent unchanged
        q_goal = arm.home.copy()
        q_goal[3] = arm.upper[3] - math.radians(3.0)
        report = controller.move_to(arm.fk(q_goal), path="joint")
        assert report.limited_ticks == 0
        Q = np.array([c.q for c in backend.sent])
        assert np.all(arm.lower + margin - 1e-12 <= Q) and np.all(arm.upper - margin + 1e-12 >= Q)


class StallingBackend(MujocoBackend):
    """The twin, with the controller's process stalled for ``stall`` s right after its ``at``-th read (descheduled
    by a busy machine, say): the arm moves on meanwhile, the samples already read are from before the stall."""

    def __init__(self, arm: armctl.Arm, at: int | None = None, stall: float = 0.0) -> None:
        super().__init__(arm)
        self.at, self.stall, self.reads = at, stall, 0
        self.sent: list[GatedCommand] = []

    def command_positions(self, command: GatedCommand) -> None:
        self.sent.append(command)
        super().command_positions(command)

    def read_positions(self) -> np.ndarray:
        q = super().read_positions()
        self.reads += 1
        if self.reads == self.at:
            MujocoBackend.wait(self, self.stall)
        return q


def _recorded_move(
    tmp_path: Path,
    at: int | None,
    stall: float = 0.0,
    speed: float = 1.0,
) -> tuple[Trajectory, RunReport, StallingBackend]:
    """A joint move of the OM-X on the twin at ``speed`` × its limits, recorded, with the loop stalled after
    read ``at`` (or never)."""
    arm = load("open_manipulator_x")
    goal = np.clip(arm.home + np.radians([70, 20, -20, 30]), arm.lower, arm.upper)
    out = tmp_path / f"rec{at}-{stall}-{speed}.csv"
    with StallingBackend(arm, at, stall) as backend, TrajectoryWriter(out, arm) as recorder:
        controller = Controller(backend, recorder=recorder)
        plan = joint_move(arm, controller.q, goal, dt=controller.dt, speed=speed)
        report = controller.follow(plan, settle=False)
        for _ in range(60):  # and hold the goal a while
            controller.tick(goal)
    return read_trajectory(out, arm), report, backend


STALL = 0.036  # s: a whole number of physics steps, so the twin's clock shows it exactly


def test_a_sample_is_stamped_when_it_was_measured_not_when_the_loop_got_to_it(tmp_path: Path) -> None:
    reference, _, _ = _recorded_move(tmp_path, None)
    stall_at = 41  # the read of tick 39 (the first two reads start the backend's gate and the controller)
    stalled, _, _ = _recorded_move(tmp_path, stall_at, STALL)
    k = stall_at - 2  # that sample's row (row 0: the arm before the first command; then one per tick)
    # lockstep physics is deterministic: up to and including the stalled sample, both runs are the same motion
    assert np.array_equal(stalled.q[: k + 1], reference.q[: k + 1])
    assert np.allclose(stalled.t[: k + 1], reference.t[: k + 1], atol=1e-9)
    assert stalled.t[k + 1] - stalled.t[k] > 0.01 + STALL - 0.002  # the gap comes after it


def test_after_a_stall_the_stream_catches_up_within_the_limits(tmp_path: Path) -> None:
    reference, ref_report, _ = _recorded_move(tmp_path, None, speed=0.5)
    stalled, report, backend = _recorded_move(tmp_path, 40, STALL, speed=0.5)
    # a plan at half the limits has room to play faster: it is back on its own clock well before the end...
    assert report.limited_ticks == 0 and ref_report.limited_ticks == 0  # ...by what the gate passes unchanged
    assert stalled.t[-1] == pytest.approx(reference.t[-1], abs=0.011)
    late = stalled.t > stalled.t[40] + 0.6  # measured: back within 0.1 deg of the unstalled run 0.55 s after
    ref_q = np.column_stack([np.interp(stalled.t[late], reference.t, reference.q[:, j]) for j in range(4)])
    assert np.abs(stalled.q[late] - ref_q).max() < math.radians(0.1)
    _assert_commands_within_limits(backend.arm, backend.sent, 0.01)


@pytest.mark.parametrize("speed", [1.0, 0.5])
def test_a_stall_never_makes_the_arm_chase_or_overshoot_its_plan(tmp_path: Path, speed: float) -> None:
    _, ref_report, _ = _recorded_move(tmp_path, None, speed=speed)
    for stall in (STALL, 0.5):
        _, report, backend = _recorded_move(tmp_path, 40, stall, speed=speed)
        assert report.limited_ticks == 0  # every command is the plan's own sample: on the path, within limits
        Q, R = np.array(report.commanded), np.array(ref_report.commanded)
        lo, hi = R.min(axis=0), R.max(axis=0)
        assert np.all(lo - 1e-12 <= Q) and np.all(hi + 1e-12 >= Q)  # a monotonic move stays monotonic
        assert np.all(np.diff(Q, axis=0) * np.sign(R[-1] - R[0]) >= -1e-12)
        _assert_commands_within_limits(backend.arm, backend.sent, 0.01)


@pytest.mark.parametrize("speed", [1.0, 0.5])
def test_a_stall_is_counted_and_announced_with_how_late_the_stream_ended(speed: float) -> None:
    """A 0.5 s stall (the twin's clock: exact) of a plan at the limits (no room to catch up: it ends 0.5 s late)
    and of one at half the limits (it makes up some: measured 0.17 s); one notice at the end, none unstalled."""
    arm = load("open_manipulator_x")
    goal = np.clip(arm.home + np.radians([70, 20, -20, 30]), arm.lower, arm.upper)
    for stall in (0.0, 0.5):
        notices: list[str] = []
        with StallingBackend(arm, 40 if stall else None, stall) as backend:
            controller = Controller(backend, on_notice=notices.append)
            plan = joint_move(arm, controller.q, goal, dt=controller.dt, speed=speed)
            report = controller.follow(plan, settle=False)
        if not stall:
            assert report.stalls == 0 and report.late < 1e-9 and not notices
            continue
        assert report.stalls == 1 and report.longest_stall == pytest.approx(stall, abs=0.002)
        if speed == 1.0:
            assert report.late == pytest.approx(stall, abs=0.015)
        else:
            assert 0.0 < report.late < stall - 0.1
        assert notices == [report.stall_summary()]
        assert notices[0] == f"ended {report.late:.1f} s late: the host stalled once, longest 500 ms"


def test_a_joint_a_little_beyond_a_limit_starts_there_and_one_far_beyond_is_refused() -> None:
    from armctl.motion.planning import START_TOLERANCE, start_within_limits

    arm = load("open_manipulator_x")
    q = arm.home.copy()
    q[1] = arm.upper[1] + 0.5 * START_TOLERANCE  # braked to a stop at the limit, overshot a little
    assert start_within_limits(arm, q)[1] == arm.upper[1]
    q[1] = arm.upper[1] + 2.0 * START_TOLERANCE
    with pytest.raises(PlanningError, match=r"joint2 is 2\.0 deg beyond its limit"):
        start_within_limits(arm, q)


def test_settling_waits_for_no_less_than_an_encoder_tick_on_servos_only() -> None:
    arm = load("wx250s")  # X-series servos: 4096 ticks a turn
    with MujocoBackend(arm) as backend:
        assert Controller(backend).settle_tolerance >= 2.0 * math.pi / 4096
    planar = load("planar_2link")  # no servo models: the fine tolerance, 0.2 mm at the tool
    assert all(j.servo is None for j in planar.joints)
    with MujocoBackend(planar) as backend:
        assert Controller(backend).settle_tolerance <= 2e-4 / planar.reach + 1e-12
