"""The control loop: plan → safety gate → backend, at a fixed rate; move, jog, replay, record, hold.

Every joint command in armctl goes through :meth:`Controller.tick`, which passes it through the backend's one
:class:`~armctl.motion.gate.SafetyGate` (:meth:`~armctl.motion.backend.Backend.safety_gate`: two controllers on one
backend share it, so the arm's limits hold whichever sends) and sends exactly what the gate returns; the measured
joints are read back after each tick and recorded when a recorder is attached. Plans are made and checked in full
before the first command. Ctrl-C or a backend fault stops the stream; on Ctrl-C the arm is brought to a stop within
its limits. Torque changes go through :meth:`Controller.set_torque` (brake first, resync on torque on), and
:meth:`Controller.resync` brakes before it restarts the gate from the measured joints.

A :class:`RunReport` has a fixed size whatever the length of the motion: counts and extremes, and the last
:data:`REPORT_HISTORY` ticks in preallocated arrays. A protective stop the backend resumed from at rest (the Bus
Watchdog, see :mod:`armctl.dynamixel.backend`) is counted in the report and announced through ``on_notice``.
"""

from __future__ import annotations

import dataclasses
import gc
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import Interrupted, ParameterError, WatchdogStop
from armctl.motion.gate import GatedCommand, SafetyGate, check_margin
from armctl.motion.planning import check_workspace, goal_joints, joint_move, line_move
from armctl.motion.retiming import measurement_tolerance
from armctl.motion.servo_inverse import ServoResponse, servo_inverse
from armctl.motion.trajectory import Trajectory, check_limits, limit_usage

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.backend import Backend
    from armctl.motion.trajectory_file import TrajectoryWriter

__all__ = [
    "Controller",
    "RunReport",
    "APPROACH_SPEED",
    "REPORT_HISTORY",
    "GRIPPER_TOLERANCE",
]

APPROACH_SPEED = 0.25  # fraction of the speed limits used to reach a replay's first sample
# A stream stopped mid-motion by the servos' Bus Watchdog (the host silent past its period) resumes from where the
# arm came to rest, healthy, at most this many times per stream; the next such stop is a fault.
MAX_RESUMES = 3
# After a late tick a stream catches up with its own clock by playing faster — at most this many times as fast,
# and only as far as the plan's speed and acceleration leave room under the limits — its rate changing by at
# most CATCH_UP_RAMP per tick (so the change of rate adds little acceleration of its own).
MAX_CATCH_UP, CATCH_UP_RAMP = 1.25, 0.01
# A tick later than this (s, beyond its period) is a host stall, counted and announced (RunReport.stalls). The
# stream stays on its path through it: its plan time advances by at most MAX_CATCH_UP periods a tick whatever
# the wall clock did. (Restarting from rest after a stall, giving up the time, was measured: it left the twin
# behind sim-bus farther from the path, 1.1-1.3 deg against 0.6-1.1 deg for two 0.3 s stalls.)
STALL = 0.1
GRIPPER_TOLERANCE = math.radians(2.0)  # rad: a gripper this close to its target got there
GRIPPER_REST = 0.2  # s: a replayed gripper that moved less than the settle tolerance this long has stopped
GRIPPER_SETTLE = 0.5  # s a gripper move may take beyond what its velocity limit needs
SETTLE_TICKS = 1.01  # encoder ticks: the finest settle tolerance a servo's reading can meet (see Controller)
REPORT_HISTORY = 4096  # ticks a RunReport keeps (41 s at 100 Hz); older ticks are counted, not kept
Progress = Callable[[float], None]
Notice = Callable[[str], None]


class RunReport:
    """What one streamed motion did, in fixed memory: ``ticks`` sent (``limited_ticks`` of them changed by the
    gate), ``resumed_stops`` protective stops resumed from at rest, ``resumed_moving_stops`` watchdog stops
    mid-motion resumed from where the arm came to rest (:data:`MAX_RESUMES` at most), the largest |commanded − measured| per joint
    (rad), and the last ``history`` ticks' plan time (s), commands and measured joints (rad) in ring buffers.
    ``stalls``: ticks later than :data:`STALL` (the host stalled), the ``longest_stall`` (s), and ``late`` (s):
    how much later than planned the stream ended (what catching up could not make up)."""

    def __init__(self, n: int, history: int = REPORT_HISTORY) -> None:
        self.ticks = 0
        self.limited_ticks = 0
        self.resumed_stops = 0
        self.resumed_moving_stops = 0
        self.stalls = 0
        self.longest_stall = 0.0
        self.late = 0.0
        self.max_tracking_error = np.zeros(n)
        self._t = np.empty(history)
        self._commanded = np.empty((history, n))
        self._measured = np.empty((history, n))

    def log(self, t: float, commanded: NDArray[np.float64], measured: NDArray[np.float64], limited: bool) -> None:
        """Keep one tick (copied into the preallocated buffers; nothing is allocated)."""
        k = self.ticks % len(self._t)
        self._t[k] = t
        self._commanded[k] = commanded
        self._measured[k] = measured
        np.maximum(self.max_tracking_error, np.abs(self._commanded[k] - self._measured[k]), out=self.max_tracking_error)
        self.ticks += 1
        self.limited_ticks += bool(limited)

    def __len__(self) -> int:
        return self.ticks

    def stall_summary(self) -> str:
        """One line on the host's stalls, e.g. ``"ended 0.4 s late: the host stalled 3 times, longest 310 ms"``
        ("" when it did not stall)."""
        if not self.stalls:
            return ""
        times = "once" if self.stalls == 1 else f"{self.stalls} times"
        return f"ended {self.late:.1f} s late: the host stalled {times}, longest {self.longest_stall * 1000:.0f} ms"

    def _window(self, buffer: NDArray[np.float64]) -> NDArray[np.float64]:
        size = len(self._t)
        if self.ticks <= size:
            return buffer[: self.ticks].copy()
        k = self.ticks % size
        return np.concatenate([buffer[k:], buffer[:k]])

    @property
    def t(self) -> NDArray[np.float64]:
        """Plan time (s) of the kept ticks (N,), oldest first."""
        return self._window(self._t)

    @property
    def commanded(self) -> NDArray[np.float64]:
        """The commands (N, n) rad the gate sent in the kept ticks."""
        return self._window(self._commanded)

    @property
    def measured(self) -> NDArray[np.float64]:
        """The joints (N, n) rad measured after each kept tick."""
        return self._window(self._measured)

    def as_arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(t (N,), commanded (N, n), measured (N, n)) of the kept ticks."""
        return self.t, self.commanded, self.measured


class Controller:
    """Drives one connected backend at ``rate_hz``.

    ``margin`` (rad) keeps commands inside the joint limits; ``speed`` (0, 1] scales every planned motion's
    speed and acceleration. ``recorder``: measured joints are written to it at every tick. ``on_notice`` is
    called with one line when the backend resumed after a protective stop at rest, and when the gate holds a
    stream back at the edge of the workspace (once per stop). A rate, speed or margin out
    of range is a :class:`~armctl.errors.ParameterError` (a ValueError), and so is a rate or margin other than
    those of a controller already driving the same backend (they share its one gate).
    """

    def __init__(
        self,
        backend: Backend,
        *,
        rate_hz: float = 100.0,
        margin: float = 0.0,
        speed: float = 1.0,
        recorder: TrajectoryWriter | None = None,
        on_notice: Notice | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ParameterError(f"rate must be positive and finite, got {rate_hz} Hz")
        if not 0 < speed <= 1:
            raise ParameterError(f"speed must be in (0, 1], got {speed}")
        self.backend = backend
        self.arm: Arm = backend.arm
        self.dt = 1.0 / rate_hz
        self.speed = speed
        self.on_notice = on_notice
        self.gate: SafetyGate = backend.safety_gate(self.dt, margin=check_margin(self.arm, margin))
        # plans (IK included) keep to the limits less the margin too, so the gate passes them unchanged
        self.plan_arm: Arm = self.arm if margin == 0 else _narrowed(self.arm, margin)
        self.recorder = recorder
        # settled when every joint is this close (rad): 0.05°, or less on a long arm, so that the tool ends
        # within ~0.2 mm of the plan — but never closer than the servos can tell: a reading is rounded to an
        # encoder tick (0.088° on an X-series servo), and a servo resting one tick off its goal (its integral
        # settled within the deadband) would otherwise hold every move for the whole settle timeout (joints
        # without a servo model are not read through an encoder: no floor)
        fine = min(math.radians(0.05), 2e-4 / max(self.arm.reach, 1e-3))
        ticks = [tick for j, tick in zip(self.arm.joints, measurement_tolerance(self.arm)) if j.servo is not None]
        self.settle_tolerance = max(fine, SETTLE_TICKS * max(ticks, default=0.0))
        self._t0: float | None = None
        self._q = self.backend.read_positions()
        self._stops_seen = backend.protective_stops
        self._workspace_stops_seen = self.gate.workspace_stops

    # ------------------------------------------------------------------------------------- measurement

    @property
    def q(self) -> NDArray[np.float64]:
        """The joints (n,) rad measured after the last tick."""
        return self._q.copy()

    def pose(self) -> NDArray[np.float64]:
        """The measured tool pose (4, 4)."""
        return self.arm.fk(self._q)

    def resync(self) -> None:
        """Re-read the arm and restart the gate from it (after hand-guiding, say). While the last command moved
        the arm, it first brakes to rest within the limits (:meth:`stop`): a restart mid-motion would drop the
        commanded velocity to zero in one tick."""
        if self.gate.moving:
            self.stop()
        self.backend.resync_gate()
        self._q = self.backend.read_positions()

    def set_torque(self, on: bool) -> None:
        """Torque on (the gate restarts from the measured joints before any command: the arm may have been moved
        or sagged meanwhile) or off (limp; braking to rest first if the arm was commanded to move)."""
        if not on and self.gate.moving:
            self.stop()
        self.backend.set_torque(on)
        if on:
            self.backend.resync_gate(force=True)  # the backend did it already; this keeps a stub honest
        self._q = self.backend.read_positions()

    # ------------------------------------------------------------------------------------------- ticks

    def tick(self, q_desired: ArrayLike, gripper: float | None = None) -> GatedCommand:
        """One control period: gate the desired joints (n,) rad, send what the gate returns, wait ``dt``, read
        the arm back (and record it). A recording starts with the arm as measured before its first command
        (at rest, where a motion starts), so that it does not begin in motion."""
        if self.recorder is not None and self._t0 is None:
            self._t0 = self.backend.measured_at
            self.recorder.write(0.0, self._q, self.backend.read_gripper())
        command = self.gate(q_desired, gripper)
        self.backend.command_positions(command)
        self.backend.wait(self.dt)
        self._q = self.backend.read_positions()
        if self.backend.protective_stops != self._stops_seen:
            self._stops_seen = self.backend.protective_stops
            if self.on_notice is not None:
                self.on_notice(self.backend.last_notice)
        if self.gate.workspace_stops != self._workspace_stops_seen:  # once per stop at the workspace's edge
            self._workspace_stops_seen = self.gate.workspace_stops
            if self.on_notice is not None and self.gate.workspace_stop is not None:
                self.on_notice(f"held at the edge of the workspace: going on, {self.gate.workspace_stop}")
        if self.recorder is not None and self._t0 is not None:
            self.recorder.write(self.backend.measured_at - self._t0, self._q, self.backend.read_gripper())
        return command

    def follow(
        self,
        trajectory: Trajectory,
        *,
        progress: Progress | None = None,
        settle: bool = True,
        gripper_lead: ServoResponse | None = None,
    ) -> RunReport:
        """Stream ``trajectory`` (times relative to its first sample) through the gate, one sample per tick of
        ``dt``, on its own clock. A tick that comes late (a busy machine) sends the next sample, not the one then
        due — skipping ahead would make the arm chase a plan ahead of it, overshooting one that already brakes at
        the limits — and the stream then catches up by playing faster, within the room the plan leaves under the
        speed and acceleration limits (see :data:`MAX_CATCH_UP`); with no room it stays late, on the same path.
        Ticks later than :data:`STALL` (the host stalled) are counted in the report and, with how late the
        stream ended, announced through ``on_notice`` at the end.
        ``gripper_lead``: the gripper servo's loop (:class:`ServoResponse`), when it has no feed-forward (see
        :meth:`replay`): the gripper is commanded the goal that makes that servo retrace the trajectory's gripper
        (:func:`servo_inverse`), and at the end must reach its last sample or rest (see :meth:`_settle`).

        A :class:`~armctl.errors.WatchdogStop` (the servos stopped themselves: the host was silent past their
        Bus Watchdog) is resumed once the arm is at rest and healthy: announced, a gentle approach from where it
        stopped to the last sample sent, and the stream goes on from there (at most :data:`MAX_RESUMES` times).
        Ctrl-C brings the arm to rest and raises :class:`Interrupted`; any other :class:`BackendError` propagates
        at once (the backend sends nothing more after a fault).
        """
        report = RunReport(self.arm.n)
        g_final = None if trajectory.gripper is None else float(trajectory.gripper[-1])  # where it must end
        if gripper_lead is not None:
            trajectory = self._gripper_led(trajectory, gripper_lead)
        stops_before = self.backend.protective_stops
        gc.collect()
        gc.freeze()  # what exists now is never scanned again: collections during the stream stay short
        t0, duration, dt = trajectory.t[0], trajectory.duration, self.dt
        usage = limit_usage(self.plan_arm, trajectory) if len(trajectory) > 2 else 1.0
        fastest = min(MAX_CATCH_UP, 1.0 / usage) if usage > 0 else MAX_CATCH_UP
        fastest = max(1.0, fastest - CATCH_UP_RAMP)  # the rate's own ramp adds a little acceleration
        tau, rate, origin = 0.0, 1.0, self.backend.now()  # plan time (s) sent, its rate, the stream's start
        on_time = 0.0  # how far behind the plan a tick normally starts (the read-back's time): not lateness
        previous = origin  # when the last tick started
        sent = 0.0  # the plan time of the last sample sent
        try:
            while True:
                now = self.backend.now()
                stalled, previous = now - previous - dt, now
                if report.ticks and stalled > STALL:
                    report.stalls += 1
                    report.longest_stall = max(report.longest_stall, stalled)
                # the sample for plan time tau is due at origin + tau - dt (one tick ahead of the arm)
                behind = (self.backend.now() - origin) - tau
                if rate == 1.0:
                    on_time = min(on_time, behind) if report.ticks else behind
                # keep playing faster while more is left to make up than slowing back down will still gain
                lag, surplus = behind - on_time, rate - 1.0
                late = lag > 0.5 * dt and lag > (surplus * surplus / (2.0 * CATCH_UP_RAMP) + surplus) * dt
                rate += min(max((fastest if late else 1.0) - rate, -CATCH_UP_RAMP), CATCH_UP_RAMP)
                if abs(rate - 1.0) < 1e-9:
                    rate = 1.0
                tau = min(tau + rate * dt, duration)
                q, g = trajectory.sample(t0 + tau)
                try:
                    command = self.tick(q, g)
                except WatchdogStop as stop:  # the servos stopped themselves: resume from where they came to rest
                    tau, rate = sent, 1.0
                    self._resume_after_stop(stop, report, trajectory, t0 + tau)
                    previous = self.backend.now()
                    origin = previous - tau  # the stream's clock goes on from the sample resumed at
                    continue
                sent = tau
                self._log(report, command, tau)
                if progress is not None:
                    progress(tau / duration if duration > 0 else 1.0)
                if tau >= duration:
                    report.late = max(0.0, (self.backend.now() - origin) - tau - on_time)
                    break
            if settle:
                self._settle(trajectory.q[-1], report, tau, g_final, exact=gripper_lead is not None)
        except KeyboardInterrupt:
            self.stop()
            raise Interrupted(report) from None
        finally:
            report.resumed_stops = self.backend.protective_stops - stops_before
        if report.stalls and self.on_notice is not None:
            self.on_notice(report.stall_summary())
        return report

    def _resume_after_stop(self, stop: WatchdogStop, report: RunReport, trajectory: Trajectory, t: float) -> None:
        """After ``stop`` (the servos stopped themselves mid-stream): once the backend finds the arm at rest and
        healthy, announce it and approach the stream's sample at ``t`` (its last sent) gently from where the arm
        came to rest, to go on from there; a stop during that approach is resumed alike. Re-raises ``stop`` (with
        why) after :data:`MAX_RESUMES` or when the backend cannot recover."""
        while True:
            why = "it stopped too often" if report.resumed_moving_stops >= MAX_RESUMES else None
            why = why or self.backend.recover_from_stop()
            if why is not None:
                raise WatchdogStop(
                    f"{stop}; not resumed: {why}",
                    servo_id=stop.servo_id,
                    joint=stop.joint,
                    silence=stop.silence,
                    period=stop.period,
                ) from None
            report.resumed_moving_stops += 1
            self._q = self.backend.read_positions()
            q, g = trajectory.sample(t)
            if self.on_notice is not None:
                self.on_notice(
                    f"the Bus Watchdog stopped the arm mid-motion after {stop.silence * 1000:.0f} ms without a "
                    f"command (limit {stop.period * 1000:.0f} ms); it came to rest healthy: resuming the remaining "
                    f"{trajectory.t[-1] - t:.2f} s of the motion from where it is"
                )
            approach = joint_move(self.plan_arm, self._q, q, dt=self.dt, speed=APPROACH_SPEED * self.speed)
            try:
                for k in range(1, len(approach)):
                    self.tick(approach.q[k], g)
                return
            except WatchdogStop as again:
                stop = again

    def _gripper_led(self, trajectory: Trajectory, lead: ServoResponse) -> Trajectory:
        """``trajectory`` with its gripper replaced by the command that makes the gripper servo retrace it
        (:func:`servo_inverse` of ``lead``), clamped into the gripper's range. The gate still
        limits its speed (and cuts what the servo could not have done: a recorded move is one it did)."""
        g, limits = trajectory.gripper, self.arm.gripper
        if g is None or limits is None or len(trajectory) < 3:
            return trajectory
        command = np.clip(servo_inverse(trajectory.t, g, lead), limits.lower, limits.upper)
        return Trajectory(trajectory.t, trajectory.q, command)

    def _log(self, report: RunReport, command: GatedCommand, t: float) -> None:
        report.log(t, command.q, self._q, command.limited)

    def _settle(
        self,
        q_final: NDArray[np.float64],
        report: RunReport,
        t: float,
        gripper: float | None = None,
        *,
        timeout: float = 2.0,
        exact: bool = False,
    ) -> None:
        """Hold the final command until every measured joint is within ``settle_tolerance`` rad of it and the
        gripper, given its final command ``gripper`` rad, within :data:`GRIPPER_TOLERANCE` of it or still (closed
        on something) — or ``timeout`` s. (A gripper servo trails a streamed target further than the joints,
        which have feed-forward: a stream ends before the gripper has got there.) ``exact`` (a replay, which
        retraces a file): the gripper must come within ``settle_tolerance`` of its command, or have rested
        (moved less than that) for :data:`GRIPPER_REST` s — closed on something, or held short of it."""
        tolerance = self.settle_tolerance
        near = tolerance if exact else GRIPPER_TOLERANCE
        rest = max(2, round(GRIPPER_REST / self.dt)) if exact else 2  # readings that must agree: at rest
        recent: list[float] = []  # the gripper's last ``rest`` readings
        for k in range(int(timeout / self.dt)):
            measured = self.backend.read_gripper() if gripper is not None else None
            if measured is not None:
                recent = [*recent[1 - rest :], measured]
            if np.max(np.abs(self._q - q_final)) <= tolerance:
                if gripper is None or measured is None:
                    return
                still = len(recent) == rest and max(recent) - min(recent) <= (tolerance if exact else 1e-4)
                if abs(measured - gripper) <= near or still:
                    return
            self._log(report, self.tick(q_final, gripper), t + (k + 1) * self.dt)

    def stop(self) -> None:
        """Bring the arm to rest as fast as the acceleration limits allow, then hold there."""
        rest = self.gate.stopping_point()
        for _ in range(int(5.0 / self.dt)):
            command = self.tick(rest)
            # at rest where it was going, or where the gate holds it at the edge of the workspace
            if np.all(self.gate.velocity == 0.0) and (
                np.array_equal(command.q, rest) or self.gate.workspace_stop is not None
            ):
                return

    # ------------------------------------------------------------------------------------------ motions

    def plan_move(
        self, goal: ArrayLike, *, path: str = "line", duration: float | None = None, mask: ArrayLike | None = None
    ) -> Trajectory:
        """Plan (not run) a move of the tool to ``goal`` (4, 4) from the measured joints; PlanningError if not
        possible. ``path``: "line" (straight Cartesian line) or "joint" (one IK, then a joint-space quintic)."""
        goal = np.asarray(goal, dtype=float)
        if path == "line":
            return line_move(self.plan_arm, self._q, goal, dt=self.dt, speed=self.speed, mask=mask, duration=duration)
        if path == "joint":
            q_goal = goal_joints(self.plan_arm, goal, self._q, mask).q
            return joint_move(self.plan_arm, self._q, q_goal, dt=self.dt, speed=self.speed, duration=duration)
        raise ValueError(f"path must be 'line' or 'joint', got {path!r}")

    def move_to(
        self,
        goal: ArrayLike,
        *,
        path: str = "line",
        duration: float | None = None,
        mask: ArrayLike | None = None,
        progress: Progress | None = None,
    ) -> RunReport:
        """Plan, check, then run a move of the tool to ``goal`` (4, 4). Nothing moves if planning fails."""
        return self.follow(self.plan_move(goal, path=path, duration=duration, mask=mask), progress=progress)

    def move_joints(
        self,
        q_goal: ArrayLike,
        *,
        speed: float | None = None,
        progress: Progress | None = None,
        gripper: float | None = None,
    ) -> RunReport:
        """A joint-space quintic to ``q_goal`` (n,) rad from the measured joints at ``speed`` (default the
        controller's), the gripper moving to ``gripper`` rad alongside."""
        plan = joint_move(
            self.plan_arm,
            self._q,
            np.asarray(q_goal, dtype=float),
            dt=self.dt,
            speed=self.speed if speed is None else speed,
        )
        if gripper is not None:
            plan = Trajectory(plan.t, plan.q, np.full(len(plan), gripper))
        return self.follow(plan, progress=progress)

    def replay(
        self,
        trajectory: Trajectory,
        *,
        speed: float = 1.0,
        source: str = "trajectory",
        progress: Progress | None = None,
        gripper_lead: ServoResponse | None = None,
    ) -> RunReport:
        """Approach the first sample slowly from wherever the arm is, then stream ``trajectory`` at its recorded
        timing played ``speed`` times as fast. Checked against the limits before anything moves. A recorded
        gripper is where its servo was: with ``gripper_lead``, the servo's loop, the gripper is sent the goals
        that make it move so again (a servo without feed-forward trails a moving goal; see :meth:`follow`)."""
        if not speed > 0:
            raise ParameterError(f"speed must be positive, got {speed}")
        check_limits(self.arm, trajectory, source=source, speed=speed)
        check_workspace(self.arm, trajectory)  # the table, the base keep-out, self-collision: before anything moves
        first = trajectory.q[0]
        g0 = None if trajectory.gripper is None else float(trajectory.gripper[0])
        self.move_joints(first, speed=APPROACH_SPEED * self.speed, gripper=g0)
        return self.follow(trajectory.scaled(1.0 / speed), progress=progress, gripper_lead=gripper_lead)

    def move_gripper(self, target: float, *, speed: float | None = None) -> float | None:
        """Move the gripper to ``target`` rad at ``speed`` (default the controller's) × its velocity limit, the
        joints holding still; returns the measured gripper angle (rad) at the end, or None when the arm has no
        gripper reading. It ticks until the gripper is within :data:`GRIPPER_TOLERANCE` of the target and still,
        or the time the move needs plus :data:`GRIPPER_SETTLE` s has passed (a gripper closing on an object
        stops short: the caller judges the result, see :meth:`gripper_reached`)."""
        g = self.arm.gripper
        if g is None:
            raise ParameterError(f"{self.arm.name} has no gripper")
        fraction = self.speed if speed is None else speed
        start = self.backend.read_gripper()
        distance = abs(target - (target if start is None else start))
        duration = distance / (g.max_velocity * fraction) + GRIPPER_SETTLE
        hold, measured = self.q, start
        for _ in range(int(duration / self.dt) + 1):
            self.tick(hold, gripper=target)
            previous, measured = measured, self.backend.read_gripper()
            if measured is None:
                continue
            near = abs(measured - target) <= GRIPPER_TOLERANCE
            still = previous is not None and abs(measured - previous) <= 1e-4
            if near and still and self.gate.gripper_at(target):
                break
        return measured

    @staticmethod
    def gripper_reached(measured: float | None, target: float) -> bool:
        """Whether a measured gripper angle (rad, None: unknown) ended within :data:`GRIPPER_TOLERANCE` of
        ``target`` rad: an unknown one did not."""
        return measured is not None and abs(measured - target) <= GRIPPER_TOLERANCE

    def record(self, duration: float | None, *, progress: Progress | None = None) -> int:
        """Sample the measured joints every ``dt`` for ``duration`` s (None: until Ctrl-C) into the recorder,
        sending no commands (torque off for hand-guiding is the caller's choice). Returns the samples taken;
        Ctrl-C ends it cleanly, every sample written."""
        if self.recorder is None:
            raise ValueError("record needs a recorder")
        start = self.backend.now()
        self._t0 = start
        recorder, first = self.recorder, self.recorder.count
        try:
            # the recorder's own row count: a Ctrl-C between writing a row and counting it cannot lose one
            while duration is None or (recorder.count - first) * self.dt <= duration + 1e-9:
                self._q = self.backend.read_positions()
                recorder.write(self.backend.measured_at - start, self._q, self.backend.read_gripper())
                if progress is not None and duration:
                    progress(min(1.0, (recorder.count - first) * self.dt / duration))
                self.backend.wait(self.dt)
        except KeyboardInterrupt:
            pass
        self.resync()
        return recorder.count - first


def _narrowed(arm: Arm, margin: float) -> Arm:
    """``arm`` with every joint's limits (and home) pulled ``margin`` rad inwards (a prismatic joint ``margin ·
    MM_PER_DEG`` m, as the gate keeps it)."""
    joints = tuple(
        dataclasses.replace(j, lower=j.lower + m, upper=j.upper - m, home=min(max(j.home, j.lower + m), j.upper - m))
        for j, m in zip(arm.joints, margin * arm.per_radian)
    )
    return dataclasses.replace(arm, joints=joints)
