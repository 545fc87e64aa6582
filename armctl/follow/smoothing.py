"""Online smoothing of a moving target with ``ruckig`` (jerk-limited, time-optimal per joint).

Every tick the leader gives a new target and its velocity (estimated from the leader's readings);
:class:`Smoother` asks ruckig for the time-optimal jerk-limited motion from the state it commanded last
(position, velocity, acceleration) to that target moving at that velocity, and takes one period of it (a target
velocity of zero: arrive at rest). armctl's follow passes no velocity: a leader's velocity estimated from its
encoder ticks (0.088° each) made the time-optimal profile chatter and track worse than a target at rest, whose
lag behind a leader moving at v is about v² / (2 a) plus the jerk limit's share (on a vx300s 0.5° at 16°/s,
1.3° at 30°/s, 4° at 60°/s). Each joint is solved on its own (no synchronisation), so each lags the target as little as its limits
allow. The limits are the follower's own: velocity and acceleration from its description, and a jerk limit the
description does not carry, :data:`JERK_PER_ACCELERATION` × the acceleration limit (the acceleration builds up to
its limit in 1 / that many seconds, 50 ms). They are scaled by :data:`LIMIT_SHARE` so that what the smoother
commands passes the follower's safety gate unchanged (the gate judges sampled differences).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, OutputParameter, Result, Ruckig, Synchronization

from armctl.errors import ParameterError
from armctl.model.arm import Arm

__all__ = ["Smoother", "Limits", "JERK_PER_ACCELERATION", "LIMIT_SHARE", "arm_limits"]

JERK_PER_ACCELERATION = 20.0  # 1/s: max jerk = 20 × max acceleration (full acceleration in 50 ms)
LIMIT_SHARE = 0.95  # of the arm's velocity and acceleration limits: headroom under the gate


class Limits:
    """Per-joint velocity (rad/s), acceleration (rad/s²) and jerk (rad/s³) limits, each (n,) and positive."""

    def __init__(self, velocity: ArrayLike, acceleration: ArrayLike, jerk: ArrayLike) -> None:
        self.velocity = np.array(velocity, dtype=float)
        self.acceleration = np.array(acceleration, dtype=float)
        self.jerk = np.array(jerk, dtype=float)
        for name, v in (("velocity", self.velocity), ("acceleration", self.acceleration), ("jerk", self.jerk)):
            if not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise ParameterError(f"smoother {name} limits must be finite and positive, got {v}")

    def scaled(self, k: float) -> Limits:
        """Velocity ×k, acceleration ×k, jerk ×k (a slower, gentler motion on the same profile shape)."""
        return Limits(self.velocity * k, self.acceleration * k, self.jerk * k)


def arm_limits(arm: Arm) -> Limits:
    """The smoother's limits for ``arm``: :data:`LIMIT_SHARE` of its velocity and acceleration limits, and
    :data:`JERK_PER_ACCELERATION` × that acceleration as jerk."""
    a = LIMIT_SHARE * arm.max_acceleration
    return Limits(LIMIT_SHARE * arm.max_velocity, a, JERK_PER_ACCELERATION * a)


class Smoother:
    """A jerk-limited target follower for ``n`` joints at period ``dt`` s, started at rest at ``q0`` (n,) rad."""

    def __init__(self, q0: ArrayLike, dt: float, limits: Limits) -> None:
        q = np.array(q0, dtype=float)
        self.n, self.dt = q.size, float(dt)
        self._otg = Ruckig(self.n, self.dt)
        self._in = InputParameter(self.n)
        self._out = OutputParameter(self.n)
        self._in.synchronization = Synchronization.No
        self.limits = limits
        self.reset(q)

    @property
    def limits(self) -> Limits:
        return self._limits

    @limits.setter
    def limits(self, limits: Limits) -> None:
        self._limits = limits
        self._in.max_velocity = limits.velocity.tolist()
        self._in.max_acceleration = limits.acceleration.tolist()
        self._in.max_jerk = limits.jerk.tolist()

    def reset(self, q: ArrayLike) -> None:
        """Start again at rest at ``q`` (n,) rad."""
        q = np.array(q, dtype=float)
        self.q, self.v, self.a = q, np.zeros(self.n), np.zeros(self.n)
        self._in.current_position = q.tolist()
        self._in.current_velocity = [0.0] * self.n
        self._in.current_acceleration = [0.0] * self.n
        self._in.target_velocity = [0.0] * self.n
        self._in.target_acceleration = [0.0] * self.n

    def step(self, target: ArrayLike, velocity: ArrayLike | None = None) -> NDArray[np.float64]:
        """The next command (n,) rad towards ``target`` (n,) rad moving at ``velocity`` (n,) rad/s (clipped to
        the velocity limits; None: at rest): one period of the time-optimal jerk-limited motion from the last
        command's state to that target state."""
        self._in.target_position = np.asarray(target, dtype=float).tolist()
        if velocity is None:
            self._in.target_velocity = [0.0] * self.n
        else:
            v = self._limits.velocity
            self._in.target_velocity = np.clip(np.asarray(velocity, dtype=float), -v, v).tolist()
        result = self._otg.update(self._in, self._out)
        if result not in (Result.Working, Result.Finished):
            raise ParameterError(f"ruckig could not smooth towards {np.asarray(target).tolist()}: {result!r}")
        self._out.pass_to_input(self._in)
        self.q = np.array(self._out.new_position)
        self.v = np.array(self._out.new_velocity)
        self.a = np.array(self._out.new_acceleration)
        return self.q.copy()
