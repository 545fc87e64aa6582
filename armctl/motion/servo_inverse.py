"""The goal that makes a position servo retrace a recorded motion: the inverse of its loop's model.

A recorded gripper is where its servo was, not what it was told. Replayed as goals, a servo without feed-forward
rounds the motion a second time (lag, its load's inertia, its integral's windup). :func:`servo_inverse` gives the
goal sequence under which a servo of :class:`ServoResponse` moves along the recording instead; its speed and
acceleration come from :func:`local_derivatives` (a recording's stamps jitter and its readings are whole encoder
ticks). Units: rad, s.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

__all__ = ["ServoResponse", "servo_inverse", "local_derivatives", "SMOOTHING"]

SMOOTHING = 3  # samples either side over which a replayed gripper's speed and acceleration are fitted


@dataclasses.dataclass(frozen=True)
class ServoResponse:
    """A position servo's PID loop on a load, in units of its P gain kp: ``lag`` = b / kp s (b: velocity feedback
    + back-EMF + friction, N·m·s/rad), ``inertia`` = J / kp s², ``integral`` = ki / kp 1/s and ``windup`` = its
    integral's clamp, rad·s. The servo moves by J y'' + b y' = kp (goal - y) + ki I, I' = goal - y, |I| <= windup."""

    lag: float
    inertia: float
    integral: float = 0.0
    windup: float = 0.0


def servo_inverse(t: NDArray[np.float64], y: NDArray[np.float64], servo: ServoResponse) -> NDArray[np.float64]:
    """The goal (rad, (m,)) that makes ``servo`` move along ``y`` (rad, sampled at times ``t`` s, (m,)): goal =
    y + lag · y' + inertia · y'' − integral · I, with the servo's own integral I run along the goals it is sent
    (y' and y'' of a parabola fitted over :data:`SMOOTHING` samples each side, least squares on the sample times:
    a recording's stamps jitter and its readings are whole encoder ticks; the servo at rest, its integral empty,
    at first)."""
    velocity, acceleration = local_derivatives(t, y, SMOOTHING)
    base = y + servo.lag * velocity + servo.inertia * acceleration
    if servo.integral == 0.0:
        return np.asarray(base, dtype=np.float64)
    goal = np.empty_like(base)
    held = 0.0  # the integral, rad·s
    for k in range(len(t)):
        goal[k] = base[k] - servo.integral * held
        if k + 1 < len(t):
            held = min(max(held + (goal[k] - y[k]) * (t[k + 1] - t[k]), -servo.windup), servo.windup)
    return goal


def local_derivatives(
    t: NDArray[np.float64], y: NDArray[np.float64], half: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(y', y'') at each sample of ``y`` (m,) at times ``t`` s (m,), m >= 3: those of the parabola fitted by least
    squares to the samples ``half`` either side (fewer at the ends, at least 3 in all)."""
    m = len(t)
    width = min(m, 2 * half + 1)
    start = np.clip(np.arange(m) - half, 0, m - width)
    rows = start[:, None] + np.arange(width)[None, :]  # (m, width) sample indices
    dt = t[rows] - t[:, None]  # about each sample: y ≈ c0 + c1·dt + c2·dt²
    basis = np.stack([np.ones_like(dt), dt, dt * dt], axis=2)  # (m, width, 3)
    normal = np.einsum("mwi,mwj->mij", basis, basis)
    rhs = np.einsum("mwi,mw->mi", basis, y[rows])
    c = np.linalg.solve(normal, rhs[..., None])[..., 0]
    return c[:, 1], 2.0 * c[:, 2]
