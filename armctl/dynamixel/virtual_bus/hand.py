"""A hand moving the limp emulated arm along a trajectory: the positions it imposes on each servo, in real time.

:class:`Hand` turns a :class:`~armctl.motion.trajectory.Trajectory` (joints rad, optionally the gripper servo
angle rad, at times s) into what each servo of the arm reads while a person moves the arm along it: through the
servo map (:mod:`armctl.dynamixel.servo_map`), each joint's angle gives its primary servo's tick and its
secondary's mirrored tick, the gripper angle the gripper servo's; Present Velocity is the rate of that tick, the
slope of the file's linear interpolation (so position and velocity agree).

Timing: the hand's clock starts at the first instruction packet the bus receives (:meth:`Hand.start`; before
that, every servo stands at the file's first sample), so a client that connects late still sees the whole file
from its start. The file's time ``t - t[0]`` then runs with the wall clock (``time.monotonic()``). Without
``loop``, the hand holds the last sample at the end. With ``loop`` it plays the file forwards, then backwards,
then forwards again, for ever: a hand cannot jump back to the start, and playing it backwards keeps every
position, speed and limit the file has (a file that ends at rest turns round at rest).

Who wins: the hand holds every joint's servos whatever their torque (a hand forcing a leader arm's joint beats
its servo; the servo reports what the hand imposes). The gripper (a leader's spring trigger, or a follower's
gripper) is the hand's only while its torque is off: with torque on, the servo moves it from where the hand left
it; torque off again, the hand takes it back where the file is then. A file without a gripper column leaves the
gripper servo alone.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from armctl.dynamixel.servo_map import Channel, Role, ServoMap
from armctl.motion.trajectory import Trajectory

__all__ = ["Hand"]


class Hand:
    """A hand moving the arm of ``servo_map`` along ``trajectory`` (its gripper column, if any, moves the gripper
    servo); ``loop``: forwards then backwards for ever. See the module docstring."""

    def __init__(self, trajectory: Trajectory, servo_map: ServoMap, *, loop: bool = False) -> None:
        if trajectory.q.shape[1] != servo_map.n:
            raise ValueError(f"the trajectory has {trajectory.q.shape[1]} joints, the arm {servo_map.n}")
        self.trajectory = trajectory
        self.loop = bool(loop)
        self.started_at: float | None = None  # time.monotonic() of the first instruction, once one came
        values = trajectory.q
        with_gripper = trajectory.gripper is not None and servo_map.gripper is not None
        if with_gripper:
            assert trajectory.gripper is not None
            values = np.column_stack([values, trajectory.gripper])
        self._values: NDArray[np.float64] = values  # (N, n [+1]) rad
        self._held: dict[int, Channel] = {
            c.servo_id: c for c in servo_map.channels if c.role is not Role.GRIPPER or with_gripper
        }

    @property
    def duration(self) -> float:
        """The file's duration, s."""
        return self.trajectory.duration

    def start(self, now: float) -> None:
        """The bus received an instruction at ``now`` (s, ``time.monotonic()``): the hand starts then (once)."""
        if self.started_at is None:
            self.started_at = float(now)

    def holds(self, servo_id: int) -> bool:
        """Whether the hand moves servo ``servo_id`` (every joint servo; the gripper's if the file moves it)."""
        return servo_id in self._held

    def yields_to_torque(self, servo_id: int) -> bool:
        """Whether servo ``servo_id`` moves on its own while its torque is on (the gripper's)."""
        return self._held[servo_id].role is Role.GRIPPER

    def file_time(self, now: float) -> tuple[float, float]:
        """``(s, rate)``: the file time ``s`` (s, within ``t[0] ~ t[-1]``) the hand is at, at ``now``, and
        ``ds/dt`` (1 forwards, -1 backwards, 0 before the start or held at the end)."""
        t = self.trajectory.t
        if self.started_at is None or now <= self.started_at:
            return float(t[0]), 0.0
        elapsed, duration = now - self.started_at, self.duration
        if duration <= 0.0:
            return float(t[0]), 0.0
        if not self.loop:
            return (float(t[-1]), 0.0) if elapsed >= duration else (float(t[0]) + elapsed, 1.0)
        phase = math.fmod(elapsed, 2.0 * duration)
        if phase <= duration:
            return float(t[0]) + phase, 1.0
        return float(t[0]) + 2.0 * duration - phase, -1.0

    def pose(self, now: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(values, rates)`` at ``now``: joints (and the gripper, if the file moves it) in rad, and their rates
        in rad/s (the slope of the segment the hand is on, times the direction of play)."""
        s, rate = self.file_time(now)
        t, v = self.trajectory.t, self._values
        if len(t) == 1:
            return v[0].copy(), np.zeros(v.shape[1])
        # the segment [i, i + 1] holding s; forwards a sample starts the segment after it, backwards the one before
        found = np.searchsorted(t, s, side="right") if rate >= 0 else np.searchsorted(t, s, side="left")
        i = int(np.clip(found - 1, 0, len(t) - 2))
        f = (s - t[i]) / (t[i + 1] - t[i])
        slope = (v[i + 1] - v[i]) / (t[i + 1] - t[i])
        return v[i] + f * (v[i + 1] - v[i]), slope * rate

    def ticks(self, servo_id: int, now: float) -> tuple[float, float]:
        """``(tick, ticks/s)`` servo ``servo_id`` reads at ``now`` (Present Position units, unrounded)."""
        c = self._held[servo_id]
        values, rates = self.pose(now)
        return c.to_tick_unrounded(float(values[c.index])), c.sign * c.model.ticks_per_rad * float(rates[c.index])
