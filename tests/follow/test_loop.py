"""The follow loop in-process on the twin (its clock simulated: deterministic, nothing timed): the start-up
approach never jumps and reports the pose, tracking within 2°, limits and the gate, a transient leader failure
tolerated, a lost leader braking and holding, a follower fault, and two pairs on one clock (bimanual)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import armctl
from armctl.errors import FollowerFault, LeaderLost
from armctl.follow.loop import FollowLoop
from armctl.follow.mapping import build_map
from armctl.follow.pair import APPROACH_SHARE, LEADER_BUDGET, PairLink, Phase
from armctl.rig.tree import JointRule
from tests.helpers import ScriptedLeader, config, load

DT = 0.01
CENTRE = np.radians([25.0, -25.0, 20.0, 15.0, 35.0, -20.0])  # ~35° from home on the wrist: an approach to make
AMPLITUDE = math.radians(10.0)
FREQUENCY = 0.25  # Hz: 15.7°/s at the peak, a calm hand
HOLD = 2.0  # s the leader holds still first (the operator holds it while the follower comes)


def calm(t: float) -> tuple[np.ndarray, float]:
    s = max(0.0, t - HOLD)
    return CENTRE + AMPLITUDE * math.sin(2 * math.pi * FREQUENCY * s), math.radians(30.0 + 20.0 * math.sin(s))


def pair(name: str, leader: armctl.Backend, follower: armctl.Backend, rules: tuple[JointRule, ...] = ()) -> PairLink:
    m = build_map(leader.arm, follower.arm, rules)
    return PairLink(name, leader, follower, m, DT, leader_simulated=True, follower_simulated=True)


class Watch:
    """Per tick: each pair's command, measured joints, target and phase."""

    def __init__(self) -> None:
        self.ticks: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, Phase]]] = []

    def __call__(self, loop: FollowLoop) -> None:
        self.ticks.append([(p.command.copy(), p.q.copy(), p.target.copy(), p.phase) for p in loop.pairs])

    def of(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Phase]]:
        rows = [t[k] for t in self.ticks]
        return (
            np.array([r[0] for r in rows]),
            np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]),
            [r[3] for r in rows],
        )


def test_start_up_approaches_slowly_then_tracks_within_2_deg() -> None:
    lead, fol = load("wx250s"), load("vx300s")
    with armctl.make_backend(fol, "sim") as follower:
        start = follower.read_positions()
        link = pair("p", ScriptedLeader(lead, calm), follower)
        watch = Watch()
        report = FollowLoop([link]).run(8.0, watch)
        final_gripper = follower.read_gripper()
    commands, measured, targets, phases = watch.of(0)
    r = report.pairs[0]
    assert r.approach_s is not None and 0.2 < r.approach_s < HOLD  # reached while the leader held still
    steps = np.abs(np.diff(np.vstack([start, commands]), axis=0))
    assert np.all(steps <= fol.max_velocity * DT + 1e-12)  # never a jump
    first = phases.index(Phase.TRACK)
    assert np.all(steps[:first] <= APPROACH_SHARE * fol.max_velocity * DT + 1e-12)  # slow until there
    # tracking: the follower measured at the end of a tick against the leader read at the start of the next
    errors = np.abs(measured[first:-1] - targets[first + 1 :])
    assert np.degrees(errors.max()) < 2.0
    assert np.degrees(r.max_error.max()) < 2.0
    assert np.all((commands >= fol.lower) & (commands <= fol.upper))
    assert r.clamped_ticks == 0 and r.leader_retries == 0
    # the gripper followed the leader's normalised opening
    g_lead = calm(8.0)[1]
    wanted = link.map.gripper(g_lead)
    assert wanted is not None and math.degrees(abs(link.gripper_target - wanted)) < 0.5  # read a tick earlier
    assert math.degrees(abs(final_gripper - wanted)) < 3.0


def test_targets_beyond_the_limits_are_clamped_counted_and_gated() -> None:
    lead, fol = load("wx250s"), load("vx300s")
    over = (JointRule("shoulder", "shoulder", offset=math.radians(120.0)),)  # -25° + 120° is past 72°
    with armctl.make_backend(fol, "sim") as follower:
        link = pair("p", ScriptedLeader(lead, calm), follower, over)
        watch = Watch()
        report = FollowLoop([link]).run(3.0, watch)
    commands = watch.of(0)[0]
    assert report.pairs[0].clamped_ticks > 0
    assert np.all((commands >= fol.lower) & (commands <= fol.upper))
    assert commands[:, 1].max() == pytest.approx(fol.upper[1], abs=math.radians(0.5))  # at the limit, not past


def test_a_transient_leader_failure_is_retried_not_fatal() -> None:
    lead, fol = load("wx250s"), load("vx300s")
    leader = ScriptedLeader(lead, calm)
    failures = int(0.5 * LEADER_BUDGET / DT)  # within the budget

    def fail_once(loop: FollowLoop) -> None:
        if report_ticks(loop) == 300:
            leader.fail(failures)

    with armctl.make_backend(fol, "sim") as follower:
        link = pair("p", leader, follower)
        report = FollowLoop([link]).run(5.0, fail_once)
    assert report.pairs[0].leader_retries == failures
    assert report.ticks == 500 and link.phase is Phase.STOPPED


def report_ticks(loop: FollowLoop) -> int:
    return loop.report.ticks


def fast(t: float) -> tuple[np.ndarray, float]:
    """The calm motion three times as wide and four times as fast (126°/s at the peak)."""
    s = max(0.0, t - HOLD)
    return CENTRE + 3 * AMPLITUDE * np.sin(2 * math.pi * 4 * FREQUENCY * s), math.radians(30.0)


@pytest.mark.parametrize("budget", [LEADER_BUDGET, 0.0], ids=["budget", "at-once"])
def test_a_lost_leader_brakes_and_holds_the_follower(budget: float) -> None:
    lead, fol = load("wx250s"), load("vx300s")
    leader = ScriptedLeader(lead, fast)

    watch = Watch()

    def lose(loop: FollowLoop) -> None:
        watch(loop)
        if loop.report.ticks == 300:  # tracking, moving fast (the sine started at 2 s)
            leader.fail(None)

    with armctl.make_backend(fol, "sim") as follower:
        link = PairLink(
            "p",
            leader,
            follower,
            build_map(lead, fol),
            DT,
            leader_simulated=True,
            follower_simulated=True,
            leader_budget=budget,
        )
        with pytest.raises(LeaderLost, match="leader lost") as info:
            FollowLoop([link]).run(10.0, lose)
        assert info.value.exit_code == 1 and info.value.report is not None
        assert info.value.report.pairs[0].leader_retries >= budget / DT
        speeds = np.abs(np.diff(watch.of(0)[0], axis=0)) / DT
        assert speeds[-1].max() > math.radians(20.0)  # it was moving when the leader went
        assert link.phase is Phase.STOPPED and not link.gate.moving  # braked to rest
        assert fol.within_limits(link.command)
        follower.wait(1.0)  # the servos settle on the last command ...
        held = follower.read_positions()
        follower.wait(1.0)  # ... and hold it
        assert np.degrees(np.abs(follower.read_positions() - held).max()) < 0.1
        assert np.degrees(np.abs(held - link.command).max()) < 1.0  # the twin servo's own steady-state error


def test_a_follower_fault_stops_that_follower_and_the_other_goes_on() -> None:
    lead, fol = load("wx250s"), load("vx300s")
    with armctl.make_backend(fol, "sim") as a, armctl.make_backend(fol, "sim") as b:
        sent = {"n": 0}
        original = b.command_positions

        def failing(command: object) -> None:
            sent["n"] += 1
            if sent["n"] > 100:
                raise armctl.BackendError("servo 4 (elbow): overload (scripted)")
            original(command)  # type: ignore[arg-type]

        b.command_positions = failing  # type: ignore[method-assign]
        links = [pair("left", ScriptedLeader(lead, calm), a), pair("right", ScriptedLeader(lead, calm), b)]
        with pytest.raises(FollowerFault, match="follower fault: pair right.*overload") as info:
            FollowLoop(links).run(4.0)
    left, right = info.value.report.pairs
    assert right.fault is not None and right.ticks == 100
    assert left.fault is None and left.ticks == 400  # the other pair ran its whole time


def test_bimanual_two_pairs_on_one_clock() -> None:
    rig = armctl.load_rig(config("rigs/aloha_bimanual"))
    assert [p.name for p in rig.pairs] == ["left_follower", "right_follower"]

    def mirrored(t: float) -> tuple[np.ndarray, float]:
        q, g = calm(t)
        return q * np.array([-1, 1, 1, -1, 1, -1]), g

    with armctl.make_backend(rig.arm("left_follower").arm, "sim") as lf:
        with armctl.make_backend(rig.arm("right_follower").arm, "sim") as rf:
            links = [
                pair("left", ScriptedLeader(rig.arm("left_leader").arm, calm), lf),
                pair("right", ScriptedLeader(rig.arm("right_leader").arm, mirrored), rf),
            ]
            watch = Watch()
            report = FollowLoop(links).run(6.0, watch)
    assert report.ticks == 600
    for k, r in enumerate(report.pairs):
        assert r.approach_s is not None and r.ticks == 600
        assert np.degrees(r.max_error.max()) < 2.0
        commands = watch.of(k)[0]
        assert np.all(np.abs(np.diff(commands, axis=0)) <= rig.arm("left_follower").arm.max_velocity * DT + 1e-12)
    # each follower went its own way (the right one mirrored)
    left_end, right_end = watch.of(0)[1][-1], watch.of(1)[1][-1]
    assert left_end[0] == pytest.approx(-right_end[0], abs=math.radians(2.0))
