"""The trajectory value: time-stamped joint positions (:class:`Trajectory`), how close it runs to the arm's speed
and acceleration limits, and re-timing it within them. Units: rad, s.

Files of trajectories (the CSV format, reading with validation, writing) are :mod:`armctl.motion.trajectory_file`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.errors import TrajectoryError
from armctl.text import fmt_joint, joint_scale

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Trajectory",
    "limit_usage",
    "retime_factor",
    "retime",
    "check_limits",
    "ACCEL_WINDOW",
    "RETIME_HINT",
    "USAGE_TOLERANCE",
]

# Accelerations are judged over this window (s): recorded servo positions carry encoder-tick noise that second
# differences at 100 Hz would turn into spurious accelerations.
ACCEL_WINDOW = 0.05
# A limit usage this close above 1 counts as at the limit: the precision a trajectory file carries. Its times are
# written to 1 us (armctl.motion.trajectory_file); a stamp rounded by 0.5 us moves a speed over one 10 ms sample
# by 1e-4 of itself and an acceleration over ACCEL_WINDOW by 2e-4 of the limit (usage, its square root: 1e-4).
# A plan at its limits (time-optimal) reads 1 + 2e-14 in memory, from float rounding alone.
USAGE_TOLERANCE = 1e-4
# The advice a too-fast trajectory's error carries (ArmctlError.hint): re-timing it (locally: armctl.motion.retiming;
# uniformly: retime) makes it fit.
RETIME_HINT = "re-time it: slow it down where it is too fast for the limits"


@dataclass(frozen=True)
class Trajectory:
    """Samples at times ``t`` (N,) s, strictly increasing, of joints ``q`` (N, n) rad and optionally the
    gripper servo angle ``gripper`` (N,) rad."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    gripper: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        t, q = np.asarray(self.t, dtype=float), np.asarray(self.q, dtype=float)
        if t.ndim != 1 or q.ndim != 2 or len(t) != len(q) or len(t) == 0:
            raise ValueError(f"trajectory needs t (N,) and q (N, n) with N ≥ 1, got {t.shape} and {q.shape}")
        if np.any(np.diff(t) <= 0):
            raise ValueError("trajectory times must be strictly increasing")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        if self.gripper is not None:
            object.__setattr__(self, "gripper", np.asarray(self.gripper, dtype=float).reshape(len(t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)

    def sample(self, t: float) -> tuple[NDArray[np.float64], float | None]:
        """Joints (n,) and gripper at time ``t`` s by linear interpolation (held at the ends)."""
        if t <= self.t[0]:
            i, f = 0, 0.0
        elif t >= self.t[-1]:
            i, f = len(self.t) - 1, 0.0
        else:
            i = int(np.searchsorted(self.t, t, side="right")) - 1
            f = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        if f == 0.0:
            q = self.q[i].copy()
            g = None if self.gripper is None else float(self.gripper[i])
        else:
            q = self.q[i] + f * (self.q[i + 1] - self.q[i])
            g = None if self.gripper is None else float(self.gripper[i] + f * (self.gripper[i + 1] - self.gripper[i]))
        return q, g

    def shifted(self, dt: float) -> Trajectory:
        """The same samples, ``dt`` s later."""
        return Trajectory(self.t + dt, self.q, self.gripper)

    def scaled(self, factor: float) -> Trajectory:
        """Played ``factor`` times slower (> 1) or faster (< 1), starting at the same time."""
        return Trajectory(self.t[0] + (self.t - self.t[0]) * factor, self.q, self.gripper)

    def velocities(self) -> NDArray[np.float64]:
        """Finite-difference joint speeds between samples, (N - 1, n) rad/s."""
        return np.diff(self.q, axis=0) / np.diff(self.t)[:, None]

    def accelerations(self, window: float = ACCEL_WINDOW) -> NDArray[np.float64]:
        """Joint accelerations (M, n) rad/s² from velocities averaged over ``window`` s (see ``ACCEL_WINDOW``)."""
        if len(self.t) < 3:
            return np.zeros((0, self.q.shape[1]))
        dt = float(np.median(np.diff(self.t)))
        k = max(1, int(round(window / dt)))
        if len(self.t) <= 2 * k:
            k = max(1, (len(self.t) - 1) // 2)
        v = (self.q[k:] - self.q[:-k]) / (self.t[k:] - self.t[:-k])[:, None]  # velocity over k samples
        tv = 0.5 * (self.t[k:] + self.t[:-k])
        return (v[k:] - v[:-k]) / (tv[k:] - tv[:-k])[:, None]


def check_limits(arm: Arm, trajectory: Trajectory, *, source: str = "trajectory", speed: float = 1.0) -> None:
    """Raise :class:`TrajectoryError` if, played ``speed`` times as fast, any joint speed or acceleration exceeds
    the arm's limits, naming the joint, the time and the factor :func:`retime` would slow it by (its ``hint`` is
    :data:`RETIME_HINT`). ``source`` names the trajectory in the message (e.g. its file)."""
    factor = retime_factor(arm, trajectory.scaled(1.0 / speed))
    if factor <= 1.0:
        return
    v = np.abs(trajectory.velocities()) * speed / arm.max_velocity
    a = np.abs(trajectory.accelerations()) * speed**2 / arm.max_acceleration
    if v.size and v.max() >= (a.max() if a.size else 0.0) ** 0.5:
        i, j = np.unravel_index(int(np.argmax(v)), v.shape)
        scale = joint_scale(arm.prismatic[j])
        what = (
            f"{arm.joint_names[j]} moves at {fmt_joint(v[i, j] * arm.max_velocity[j], arm.prismatic[j], '.1f', '/s')} "
            f"(limit {arm.max_velocity[j] * scale:.1f}) at t = {trajectory.t[i]:.3f} s"
        )
    else:
        i, j = np.unravel_index(int(np.argmax(a)), a.shape)
        scale = joint_scale(arm.prismatic[j])
        what = (
            f"{arm.joint_names[j]} accelerates at "
            f"{fmt_joint(a[i, j] * arm.max_acceleration[j], arm.prismatic[j], '.0f', '/s²')} "
            f"(limit {arm.max_acceleration[j] * scale:.0f})"
        )
    raise TrajectoryError(f"{source}: too fast: {what}; it needs to play {factor:.2f}× slower", hint=RETIME_HINT)


def limit_usage(arm: Arm, trajectory: Trajectory) -> float:
    """The time scale at which ``trajectory`` would just touch a speed or acceleration limit: the largest of
    |velocity| / limit and √(|acceleration| / limit) over every sample and joint (0 for a still trajectory;
    above 1: too fast; 0.5: it could play twice as fast)."""
    v = np.abs(trajectory.velocities()) / arm.max_velocity
    a = np.abs(trajectory.accelerations()) / arm.max_acceleration
    return float(max(v.max() if v.size else 0.0, math.sqrt(a.max()) if a.size else 0.0))


def retime_factor(arm: Arm, trajectory: Trajectory) -> float:
    """How many times slower ``trajectory`` must play to respect every speed and acceleration limit (≥ 1; 1
    within :data:`USAGE_TOLERANCE` of the limits)."""
    usage = limit_usage(arm, trajectory)
    return 1.0 if usage <= 1.0 + USAGE_TOLERANCE else usage


def retime(arm: Arm, trajectory: Trajectory, margin: float = 1.02) -> Trajectory:
    """The same path, uniformly slowed just enough (times a small ``margin``) to respect the limits.

    Slowing stretches the sample spacing, which changes how many samples the acceleration window spans, so
    the factor is re-measured until the slowed path passes.
    """
    for _ in range(20):
        factor = retime_factor(arm, trajectory)
        if factor <= 1.0:
            return trajectory
        trajectory = trajectory.scaled(factor * margin)
    raise TrajectoryError("could not re-time the trajectory within the limits")
