"""The safety gate: the one step every joint command passes before it reaches a backend.

Per control tick of ``dt`` seconds the gate (1) clamps the desired position into the joint limits less a margin,
(2) limits the velocity so that the joint can always brake in time before each limit, and before a target that
holds still (a moving target is tracked as a stream of samples),
(3) limits the change of velocity by the acceleration limit, (4) caps the velocity and the step per tick, and
(5) clamps once more. It returns a :class:`GatedCommand`: exactly what will be sent, which backends require — a
bare array is refused, so no code path can skip the gate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import ParameterError

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["GatedCommand", "SafetyGate", "check_margin"]

_GATE_TOKEN = object()


@dataclass(frozen=True)
class GatedCommand:
    """Joint positions (n,) rad (and a gripper servo angle in rad, or None) that passed the gate at time ``t`` s.

    ``limited`` says whether the gate changed the request. Only :class:`SafetyGate` can make one.
    """

    q: NDArray[np.float64]
    t: float
    gripper: float | None = None
    limited: bool = False
    _token: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self._token is not _GATE_TOKEN:
            raise TypeError("a GatedCommand comes only from SafetyGate: pass the command through the gate")


def check_margin(arm: Arm, margin: float) -> float:
    """``margin`` (rad) if it is one the gate can keep: non-negative, and leaving every joint of ``arm`` some
    range; else :class:`~armctl.errors.ParameterError` (a ValueError) naming the narrowest joint, in degrees."""
    span = arm.upper - arm.lower
    if not margin >= 0 or np.any(span <= 2 * margin):
        j = int(np.argmin(span))
        raise ParameterError(
            f"margin {math.degrees(margin):g} deg must be non-negative and leave every joint some range "
            f"({arm.joint_names[j]}, the narrowest, spans {math.degrees(span[j]):g} deg)"
        )
    return margin


class SafetyGate:
    """Position, velocity, acceleration and step limits for one arm at a fixed control period ``dt`` (s).

    ``margin`` (rad) keeps commands that far inside the joint limits. ``velocity_scale`` (0, 1] scales the
    configured velocity limits (e.g. a slow approach). ``max_step`` (rad) caps the change per tick, default the
    velocity limit times ``dt``. Call :meth:`reset` with the measured joints before the first command.
    """

    def __init__(
        self,
        arm: Arm,
        dt: float,
        *,
        margin: float = 0.0,
        velocity_scale: float = 1.0,
        max_step: float | ArrayLike | None = None,
    ) -> None:
        if not dt > 0:
            raise ParameterError(f"dt must be positive, got {dt} s")
        if not 0 < velocity_scale <= 1:
            raise ParameterError(f"velocity_scale must be in (0, 1], got {velocity_scale}")
        check_margin(arm, margin)
        self.arm, self.dt = arm, float(dt)
        self.lower = arm.lower + margin
        self.upper = arm.upper - margin
        self.max_velocity = arm.max_velocity * velocity_scale
        self.max_acceleration = arm.max_acceleration.copy()
        self.max_step = (
            self.max_velocity * self.dt
            if max_step is None
            else np.broadcast_to(np.asarray(max_step, dtype=float), (arm.n,)).copy()
        )
        g = arm.gripper
        self._gripper_limits = None if g is None else (g.lower, g.upper, g.max_velocity * velocity_scale * self.dt)
        self._q: NDArray[np.float64] | None = None
        self._v = np.zeros(arm.n)
        self._target = np.full(arm.n, np.nan)
        self._gripper: float | None = None
        self._t = 0.0

    @property
    def last(self) -> NDArray[np.float64] | None:
        """The last position sent (n,) rad, or None before :meth:`reset`."""
        return None if self._q is None else self._q.copy()

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The commanded joint velocity (n,) rad/s over the last tick."""
        return self._v.copy()

    def stopping_point(self) -> NDArray[np.float64]:
        """Where the joints (n,) rad come to rest if they brake now at the acceleration limit (within limits)."""
        if self._q is None:
            raise RuntimeError("SafetyGate.reset(measured joints) must come before stopping_point()")
        v = self._v
        distance = v * v / (2.0 * self.max_acceleration) + np.abs(v) * self.dt / 2.0
        return np.clip(self._q + np.sign(v) * distance, self.lower, self.upper)

    def reset(self, q_measured: ArrayLike, t: float = 0.0, gripper: float | None = None) -> None:
        """Start from the measured joints (n,) rad at rest, at controller time ``t`` s."""
        q = np.asarray(q_measured, dtype=float)
        if q.shape != (self.arm.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"measured joints must be finite with shape ({self.arm.n},), got {q}")
        self._q = q.copy()
        self._target = q.copy()
        self._v = np.zeros(self.arm.n)
        self._gripper = gripper
        self._t = t

    def __call__(self, q_desired: ArrayLike, gripper: float | None = None) -> GatedCommand:
        """Gate one tick's desired joints (n,) rad (and gripper angle rad) into the command to send."""
        if self._q is None:
            raise RuntimeError("SafetyGate.reset(measured joints) must come before the first command")
        desired = np.asarray(q_desired, dtype=float)
        if desired.shape != (self.arm.n,) or not np.all(np.isfinite(desired)):
            raise ValueError(f"desired joints must be finite with shape ({self.arm.n},), got {desired}")
        dt = self.dt
        target = np.clip(desired, self.lower, self.upper)
        distance = target - self._q
        # one braking-speed evaluation for three distances: to the target, and to each limit
        brake_target, brake_lower, brake_upper = self._braking_speed(
            np.stack([np.abs(distance), self._q - self.lower, self.upper - self._q])
        )
        v = distance / dt
        # a target that holds still is a place to stop: arrive no faster than the joint can still stop by it
        # (a moving target is a stream of samples to track, not to stop at)
        holding = target == self._target
        v = np.where(holding, np.copysign(np.minimum(np.abs(v), brake_target), distance), v)
        # ... and never faster towards a limit than the joint can stop by it (a target can move behind a joint)
        dv = self.max_acceleration * dt
        low = np.maximum.reduce([-brake_lower, self._v - dv, -self.max_velocity, -self.max_step / dt])
        high = np.minimum.reduce([brake_upper, self._v + dv, self.max_velocity, self.max_step / dt])
        q = np.clip(self._q + np.clip(v, low, high) * dt, self.lower, self.upper)
        self._v = (q - self._q) / dt
        self._q = q
        self._target = target
        self._t += dt
        gripper_cmd = self._gate_gripper(gripper)
        limited = float(np.max(np.abs(q - desired))) > 1e-12 or (
            gripper is not None and gripper_cmd is not None and not math.isclose(gripper_cmd, gripper, abs_tol=1e-12)
        )
        sent = q.copy()
        sent.setflags(write=False)
        return GatedCommand(sent, self._t, gripper_cmd, bool(limited), _GATE_TOKEN)

    def _braking_speed(self, distance: NDArray[np.float64]) -> NDArray[np.float64]:
        """The fastest speed (n,) rad/s for this tick from which a joint, slowing by a·dt per tick, stops within
        ``distance`` (n,) rad. In units of a·dt a speed k + f (0 ≤ f < 1) covers (k + 1)·f + k(k + 1)/2 units of
        a·dt² before it stops, this tick included; solving that for the largest k, then f, keeps the last
        deceleration within the limit too."""
        a, dt = self.max_acceleration, self.dt
        units = np.maximum(distance, 0.0) / (a * dt * dt)
        k = np.floor((np.sqrt(1.0 + 8.0 * units) - 1.0) / 2.0)
        f = np.clip((units - k * (k + 1.0) / 2.0) / (k + 1.0), 0.0, 1.0)
        return (k + f) * a * dt

    def _gate_gripper(self, gripper: float | None) -> float | None:
        if gripper is None or self._gripper_limits is None:
            return self._gripper
        if not math.isfinite(gripper):
            raise ValueError(f"gripper angle must be finite, got {gripper}")
        lo, hi, step = self._gripper_limits
        target = min(max(gripper, lo), hi)
        current = target if self._gripper is None else self._gripper
        self._gripper = current + min(max(target - current, -step), step)
        return self._gripper
