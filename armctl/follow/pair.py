"""One leader → follower pair: read the leader, map, clamp, smooth, gate, command, measure.

A pair starts in the *approach*: the follower moves to the leader's (mapped) pose with the smoother at
:data:`APPROACH_SHARE` of its limits, following the leader if it moves meanwhile, until every joint's command is
within :data:`APPROACH_TOLERANCE` of it (and the measured joints within :data:`APPROACH_MEASURED_TOLERANCE`); then it *tracks* at the full smoother limits (the smoother's state carries
over: no jump at the switch). Targets outside the follower's limits are clamped into them (counted) and every
command goes through the follower's safety gate.

Budgets: a leader read that fails (after the link's own retries) is retried on every tick — a leader whose
backend latched the fault is reconnected — while the follower keeps moving smoothly to the last target; no
reading for :data:`LEADER_BUDGET` s on the loop's clock is :class:`~armctl.errors.LeaderLost`. A follower whose
backend fails is stopped (its backend sends nothing more) and the fault is kept in :attr:`PairLink.fault`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.errors import BackendError, LeaderLost
from armctl.follow.mapping import JointMap
from armctl.follow.smoothing import LIMIT_SHARE, Smoother, arm_limits

if TYPE_CHECKING:
    from collections.abc import Callable

    from armctl.follow.record import PairRecorder
    from armctl.motion.backend import Backend

__all__ = ["PairLink", "PairReport", "Phase", "APPROACH_SHARE", "APPROACH_TOLERANCE", "LEADER_BUDGET"]

APPROACH_SHARE = 0.25  # of the smoother's limits during the start-up approach
# The follower is "at the leader's pose" when every joint's command is within APPROACH_TOLERANCE of it and every
# measured joint within APPROACH_MEASURED_TOLERANCE (a servo's own steady-state error under load may exceed 1°;
# an arm held back by an obstacle does not pass)
APPROACH_TOLERANCE = math.radians(1.0)  # rad
APPROACH_MEASURED_TOLERANCE = math.radians(5.0)  # rad
LEADER_BUDGET = 0.1  # s on the loop's clock without a leader reading before the leader is lost


class Phase(Enum):
    APPROACH = "approach"
    TRACK = "track"
    STOPPED = "stopped"  # braked and holding (the leader was lost, Ctrl-C, the end)
    FAULTED = "faulted"  # the follower's backend failed: nothing more is sent to it


@dataclass
class PairReport:
    """What one pair did: ``ticks`` commanded, ``approach_s`` (s from the start until the follower was at the
    leader's pose; None if never), ``clamped_ticks`` (targets clamped into the follower's limits),
    ``limited_ticks`` (commands the gate changed), ``leader_retries`` (failed leader reads retried),
    ``max_error`` (n,) rad: the largest |measured follower − mapped leader| per joint while tracking, and
    ``fault`` (the follower's error message, if it failed)."""

    name: str
    ticks: int = 0
    approach_s: float | None = None
    clamped_ticks: int = 0
    limited_ticks: int = 0
    leader_retries: int = 0
    max_error: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    fault: str | None = None


class PairLink:
    """One pair, driven by :class:`~armctl.follow.loop.FollowLoop` at period ``dt`` s. ``leader`` and
    ``follower`` are connected backends (the leader's torque is the caller's: off, to be moved by hand);
    ``*_simulated``: the backend's clock is simulated (the loop steps it by ``dt`` each tick)."""

    def __init__(
        self,
        name: str,
        leader: Backend,
        follower: Backend,
        joint_map: JointMap,
        dt: float,
        *,
        leader_simulated: bool = False,
        follower_simulated: bool = False,
        recorder: PairRecorder | None = None,
        leader_budget: float = LEADER_BUDGET,
    ) -> None:
        self.name, self.leader, self.follower, self.map, self.dt = name, leader, follower, joint_map, dt
        self.leader_simulated, self.follower_simulated = leader_simulated, follower_simulated
        self.recorder, self.leader_budget = recorder, leader_budget
        arm = follower.arm
        self.gate = follower.safety_gate(dt)
        self.q = follower.read_positions()
        self.limits = arm_limits(arm)
        self.smoother = Smoother(self.q, dt, self.limits.scaled(APPROACH_SHARE))
        g = arm.gripper
        self._gripper_speed = None if g is None else LIMIT_SHARE * g.max_velocity
        self._gripper_cmd = follower.read_gripper()
        self.phase = Phase.APPROACH
        self.report = PairReport(name, max_error=np.zeros(arm.n))
        self.target = np.clip(self.q, arm.lower, arm.upper)
        self.gripper_target: float | None = None
        self.command: NDArray[np.float64] = self.q.copy()
        self.leader_q: NDArray[np.float64] | None = None
        self.fault: BackendError | None = None
        self._lost_since: float | None = None
        self._fresh = False
        self._rest: NDArray[np.float64] | None = None  # the braking target, once braking started

    @property
    def active(self) -> bool:
        return self.phase in (Phase.APPROACH, Phase.TRACK)

    # ------------------------------------------------------------------------------------------- the leader

    def read_leader(self) -> None:
        """The leader's I/O alone: read it and keep the reading (or the error) for :meth:`take_leader`."""
        try:
            self._leader_reading: tuple[NDArray[np.float64], float | None] | BackendError = (
                self.leader.read_positions(),
                self.leader.read_gripper(),
            )
        except BackendError as exc:
            self._leader_reading = exc

    def sense(self, clock: Callable[[], float]) -> None:
        """Read the leader and set the target: :meth:`read_leader`, then :meth:`take_leader`."""
        self.read_leader()
        self.take_leader(clock)

    def take_leader(self, clock: Callable[[], float]) -> None:
        """Set the target (mapped, clamped) from the reading :meth:`read_leader` kept. A failed read (after the
        link's own retries) keeps the last target and is retried next tick; :class:`LeaderLost` once no reading
        came for the budget since the first failure was seen (``clock()``: the loop's clock, s)."""
        reading = self._leader_reading
        if isinstance(reading, BackendError):
            self._fresh = False
            self.report.leader_retries += 1
            now = clock()
            if self._lost_since is None:
                self._lost_since = now
            if now - self._lost_since >= self.leader_budget:
                raise LeaderLost(
                    f"leader lost: pair {self.name}: the leader {self.leader.arm.name} gave no reading for "
                    f"{(now - self._lost_since) * 1000:.0f} ms (budget {self.leader_budget * 1000:.0f} ms): "
                    f"{reading}; the follower braked and holds"
                ) from None
            self._reconnect_leader()
            return
        q_l, g_l = reading
        self._lost_since, self._fresh = None, True
        self.leader_q = q_l
        arm = self.follower.arm
        wanted = self.map.joints(q_l)
        self.target = np.clip(wanted, arm.lower, arm.upper)
        g = self.map.gripper(g_l)
        self.gripper_target = g
        clamped = not np.array_equal(self.target, wanted)
        if self.phase is Phase.TRACK:  # the follower measured at the end of the last tick, against the leader now
            np.maximum(self.report.max_error, np.abs(self.q - self.target), out=self.report.max_error)
        if g is not None and arm.gripper is not None:
            self.gripper_target = min(max(g, arm.gripper.lower), arm.gripper.upper)
            clamped = clamped or self.gripper_target != g
        self.report.clamped_ticks += clamped

    def _reconnect_leader(self) -> None:
        """A leader backend that latched a fault reads nothing more: reconnect it (torque stays off)."""
        if getattr(self.leader, "fault", None) is None:
            return
        try:
            self.leader.close()
            self.leader.connect()
        except (BackendError, OSError):
            pass

    # ----------------------------------------------------------------------------------------- the follower

    def send(self) -> None:
        """One smoothed, gated command to the follower (a follower fault stops the pair)."""
        q = self.smoother.step(self.target)
        grip = self._gripper_step()
        try:
            command = self.gate(q, grip)
            self.follower.command_positions(command)
        except BackendError as exc:
            self.faulted(exc)
            return
        self.command = np.array(command.q)
        self.report.ticks += 1
        self.report.limited_ticks += command.limited

    def _gripper_step(self) -> float | None:
        """The gripper's next angle: rate-limited towards its target (at the approach share while approaching)."""
        target, speed = self.gripper_target, self._gripper_speed
        if target is None or speed is None:
            return None
        if self._gripper_cmd is None:
            self._gripper_cmd = target
            return None  # the gate holds a gripper it never measured; it starts from the next reading
        share = APPROACH_SHARE if self.phase is Phase.APPROACH else 1.0
        step = share * speed * self.dt
        self._gripper_cmd += min(max(target - self._gripper_cmd, -step), step)
        return self._gripper_cmd

    def read_follower(self) -> None:
        """The follower's read-back I/O alone; the reading (or the error) is kept for :meth:`take_follower`."""
        try:
            self._follower_reading: tuple[NDArray[np.float64], float | None] | BackendError = (
                self.follower.read_positions(),
                self.follower.read_gripper(),
            )
        except BackendError as exc:
            self._follower_reading = exc

    def measure(self, t: float) -> None:
        """Read the follower back after the tick: :meth:`read_follower`, then :meth:`take_follower`."""
        self.read_follower()
        self.take_follower(t)

    def take_follower(self, t: float) -> None:
        """Take the follower's read-back of the tick ending at ``t`` s: judge the approach, and record (a failed
        read stops the pair)."""
        reading = self._follower_reading
        if isinstance(reading, BackendError):
            self.faulted(reading)
            return
        self.q, g_f = reading
        arrived = np.max(np.abs(self.command - self.target)) <= APPROACH_TOLERANCE
        near = np.max(np.abs(self.q - self.target)) <= APPROACH_MEASURED_TOLERANCE
        if self.phase is Phase.APPROACH and arrived and near and self._fresh:
            self.phase = Phase.TRACK
            self.report.approach_s = t
            self.smoother.limits = self.limits
        if self.recorder is not None:
            self.recorder.write(t, self.leader_q if self._fresh else None, self.q, g_f, self.command)

    def record_brake(self, t: float) -> None:
        """Record a braking tick (the follower read back; no leader reading) when recording."""
        if self.recorder is None or self.phase is Phase.FAULTED:
            return
        try:
            self.q = self.follower.read_positions()
            g_f = self.follower.read_gripper()
        except BackendError as exc:
            self.faulted(exc)
            return
        self.recorder.write(t, None, self.q, g_f, self.command)

    def faulted(self, exc: BackendError) -> None:
        """Stop this pair for the follower's fault ``exc`` (its backend sends nothing more; nor does the loop)."""
        self.phase, self.fault = Phase.FAULTED, exc
        self.report.fault = str(exc)

    # -------------------------------------------------------------------------------------------- stopping

    def brake_tick(self) -> bool:
        """One tick of braking to rest within the acceleration limits (the gate's stopping point); True once at
        rest and holding."""
        if self.phase is Phase.FAULTED:
            return True
        if self._rest is None:  # where the joints stop braking now: fixed once (a moving rest point runs away)
            self._rest = self.gate.stopping_point()
        rest = self._rest
        try:
            command = self.gate(rest, self._gripper_cmd)
            self.follower.command_positions(command)
        except BackendError as exc:
            self.faulted(exc)
            return True
        self.command = np.array(command.q)
        done = bool(np.all(self.gate.velocity == 0.0) and np.array_equal(command.q, rest))
        if done:
            self.phase = Phase.STOPPED
        return done
