"""Feed-forward for the twin's servos, shared by the in-process backend and the twin behind a virtual bus.

:class:`~armctl.twin.backend.MujocoBackend` (``ServoLoop.TUNED``) and :class:`~armctl.twin.bus_physics.TwinPhysics`
(a servo whose Feedforward 1st/2nd Gain registers are non-zero) drive a joint's MuJoCo ``pid`` actuator the same
way: the desired velocity of the goal stream into its ``vel`` input and, into its ``ff`` (torque) input, the
torque the commanded motion needs — back-EMF + gearbox damping × velocity plus the arm's inertia (mass matrix at
the present pose) × acceleration; :class:`GoalRate` gets the velocity and acceleration from successive goals.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GoalRate", "motion_torque"]


class GoalRate:
    """Velocity and acceleration of a stream of goals, by finite differences of successive (goal, time) pairs.

    A goal less than ``min_period`` s after the last replaces it (recomputed from the one before), so that goals
    which belong together but arrive a moment apart (the two servos of a joint) count once."""

    def __init__(self, min_period: float = 0.0) -> None:
        self.min_period = float(min_period)
        self._last: tuple[NDArray[np.float64], float, NDArray[np.float64]] | None = None
        self._before: tuple[NDArray[np.float64], float, NDArray[np.float64]] | None = None

    def reset(self) -> None:
        """Forget the stream (the next goal starts from rest)."""
        self._last = self._before = None

    def update(self, q: ArrayLike, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Take goal ``q`` at time ``t`` s; returns ``(velocity, acceleration, period)`` — zeros and 0 for the
        first goal, or one at the same time as the last."""
        q = np.array(q, dtype=float)
        if self.min_period > 0 and self._last is not None and 0 <= t - self._last[1] < self.min_period:
            self._last = self._before
        previous = self._last
        velocity, acceleration, period = np.zeros_like(q), np.zeros_like(q), 0.0
        if previous is not None and t > previous[1]:
            period = t - previous[1]
            velocity = (q - previous[0]) / period
            acceleration = (velocity - previous[2]) / period
        self._before, self._last = previous, (q, t, velocity)
        return velocity, acceleration, period


def motion_torque(
    model: Any,
    data: Any,
    dofs: ArrayLike,
    velocity: ArrayLike,
    acceleration: ArrayLike,
    damping: ArrayLike,
    mass: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Torque (N·m) at ``dofs`` for the desired ``velocity``/``acceleration`` there: ``damping`` (N·m·s/rad, per
    dof) × velocity + (mass matrix at the present pose × acceleration) at those dofs. ``mass`` is an optional
    (nv, nv) scratch buffer. Gravity is not included (the caller adds its own compensation)."""
    import mujoco

    if mass is None:
        mass = np.zeros((model.nv, model.nv))
    dofs = np.asarray(dofs, dtype=int)
    mujoco.mj_fullM(model, data, mass)
    qacc = np.zeros(model.nv)
    qacc[dofs] = acceleration
    return np.asarray(damping, dtype=float) * np.asarray(velocity, dtype=float) + (mass @ qacc)[dofs]
