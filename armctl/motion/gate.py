"""The safety gate: the one step every joint command passes before it reaches a backend.

Per control tick of ``dt`` seconds the gate (1) clamps the desired position into the joint limits less a margin,
(2) limits the velocity so that the joint can always brake in time before each limit, and before a target that
holds still (a moving target is tracked as a stream of samples),
(3) limits the change of velocity by the acceleration limit, (4) caps the velocity and the step per tick, and
(5) clamps once more (a joint that starts outside the margin is brought in at those limits, never pushed out), and
(6) keeps the arm inside its workspace (the table, the keep-outs, self-collision: :mod:`armctl.motion.collision`),
the command and every tick of braking to rest from it, else it brakes along the stop checked a tick earlier. It
returns a :class:`GatedCommand`: exactly what will be sent, checked finite and inside the limits first.

One gate per arm: a backend hands out its own gate (:meth:`armctl.motion.backend.Backend.safety_gate`) and accepts
only the latest command that gate issued, once (a standalone gate is a dry run: backends refuse its commands).
Commands cannot be built, copied, subclassed or changed: the constructor refuses, the issuing token lives in a
closure, ``q`` is a private read-only copy, and the backend compares what it is given with the gate's own record.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import ParameterError
from armctl.motion.collision import braking_outside, checks_anything, workspace_violation

if TYPE_CHECKING:
    from collections.abc import Callable

    from armctl.model.arm import Arm

__all__ = [
    "GatedCommand",
    "SafetyGate",
    "check_margin",
    "MAX_PERIOD",
    "MIN_PERIOD",
    "ForgedCommand",
    "WORKSPACE_RELEASE",
]

MAX_PERIOD = 1.0  # s: the longest control period a gate takes (a servo interpolates between ticks, not across 1e6 s)
MIN_PERIOD = 1e-4  # s: 10 kHz, far beyond any bus
# s: a workspace stop counts as over once commands have passed the workspace check this long (a stream creeping
# along the edge, passing and failing by turns, is one stop, announced once)
WORKSPACE_RELEASE = 0.25
_CREEP = 1e-12  # rad a tick: below this a joint's stopping point is where it is


class ForgedCommand(TypeError):
    """An object posing as a :class:`GatedCommand` that its gate did not issue, or issued and then saw altered."""


class GatedCommand:
    """Joint positions (n,) rad (and a gripper servo angle in rad, or None) that passed the gate: its ``seq``-th
    command, at gate time ``t`` s. ``limited`` says whether the gate changed the request. Only a
    :class:`SafetyGate` makes one; it cannot be constructed, subclassed, copied or modified."""

    __slots__ = ("_q", "_t", "_gripper", "_limited", "_seq", "_gate", "_seal")
    _q: NDArray[np.float64]
    _t: float
    _gripper: float | None
    _limited: bool
    _seq: int
    _gate: SafetyGate
    _seal: object

    def __init__(self, *args: object, **kwargs: object) -> None:
        raise TypeError("a GatedCommand comes only from SafetyGate: pass the command through the gate")

    def __init_subclass__(cls, **kwargs: Any) -> NoReturn:
        raise TypeError("GatedCommand cannot be subclassed: commands come only from SafetyGate")

    def __setattr__(self, name: str, value: object) -> NoReturn:
        raise AttributeError("a GatedCommand is read-only")

    def __delattr__(self, name: str) -> NoReturn:
        raise AttributeError("a GatedCommand is read-only")

    def __reduce__(self) -> NoReturn:
        raise TypeError("a GatedCommand cannot be copied or pickled: gate the joints again")

    def __copy__(self) -> NoReturn:
        self.__reduce__()

    def __deepcopy__(self, memo: object) -> NoReturn:
        self.__reduce__()

    @property
    def q(self) -> NDArray[np.float64]:
        """Joint positions (n,) rad, read-only."""
        return self._q.view()

    @property
    def t(self) -> float:
        """Gate time (s) of this command: ``seq`` periods after the gate's last reset."""
        return self._t

    @property
    def gripper(self) -> float | None:
        """Gripper servo angle (rad), or None: leave it where it is."""
        return self._gripper

    @property
    def limited(self) -> bool:
        """Whether the gate changed the request."""
        return self._limited

    @property
    def seq(self) -> int:
        """The gate's running count of commands issued: strictly increasing."""
        return self._seq

    def __repr__(self) -> str:
        return f"GatedCommand(q={self._q!r}, t={self._t}, gripper={self._gripper}, seq={self._seq})"


def _sealer() -> tuple[Callable[..., GatedCommand], Callable[[object], bool]]:
    """The two functions that make and recognise commands; the token they share lives only in this closure."""
    token = object()
    new, setattr_ = object.__new__, object.__setattr__

    def make(gate: SafetyGate, q: NDArray[np.float64], t: float, gripper: float | None, limited: bool, seq: int):
        command = new(GatedCommand)
        for name, value in (
            ("_q", q),
            ("_t", t),
            ("_gripper", gripper),
            ("_limited", limited),
            ("_seq", seq),
            ("_gate", gate),
            ("_seal", token),
        ):
            setattr_(command, name, value)
        return command

    def sealed(command: object) -> bool:
        return type(command) is GatedCommand and getattr(command, "_seal", None) is token

    return make, sealed


_make_command, _sealed = _sealer()
del _sealer


def _finite_positive(name: str, values: NDArray[np.float64], unit: str, names: tuple[str, ...]) -> None:
    bad = ~(np.isfinite(values) & (values > 0))
    if np.any(bad):
        j = int(np.argmax(bad))
        raise ParameterError(f"{names[j]}: {name} must be finite and positive, got {values[j]} {unit}")


def check_margin(arm: Arm, margin: float) -> float:
    """``margin`` (rad) if it is one the gate can keep: finite, non-negative, and leaving every joint of ``arm``
    some range (a prismatic joint keeps ``margin · arm.per_radian`` m: 1 mm per degree); else
    :class:`~armctl.errors.ParameterError` (a ValueError) naming the narrowest joint, in degrees or mm."""
    span = (arm.upper - arm.lower) / arm.per_radian  # in the margin's terms: rad, or m per MM_PER_DEG
    if not (math.isfinite(margin) and margin >= 0) or np.any(span <= 2 * margin):
        j = int(np.argmin(span))
        joint = arm.joints[j]
        width = (arm.upper[j] - arm.lower[j]) * joint.to_display
        raise ParameterError(
            f"margin {math.degrees(margin):g} deg must be finite, non-negative and leave every joint some range "
            f"({arm.joint_names[j]}, the narrowest, spans {width:g} {joint.unit}"
            + ("; a margin of k deg keeps it k mm inside)" if joint.prismatic else ")")
        )
    return margin


class SafetyGate:
    """Position, velocity, acceleration and step limits for one arm at a fixed control period ``dt`` (s, in
    [:data:`MIN_PERIOD`, :data:`MAX_PERIOD`]).

    ``margin`` (rad) keeps commands that far inside the joint limits (a prismatic joint ``margin ·
    arm.per_radian`` m: 1 mm per degree). ``velocity_scale`` (0, 1] scales the configured velocity limits (e.g. a
    slow approach). ``max_step`` (rad, m for a prismatic joint; positive) caps the change per tick,
    default (and at most) the velocity limit times ``dt``. Call :meth:`reset` with the measured joints before the
    first command (a backend's own gate comes reset). Non-finite limits, margins or periods are a
    :class:`~armctl.errors.ParameterError`.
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
        if not MIN_PERIOD <= dt <= MAX_PERIOD:
            raise ParameterError(f"dt must be in [{MIN_PERIOD:g}, {MAX_PERIOD:g}] s (1e4 ~ 1 Hz), got {dt} s")
        if not (math.isfinite(velocity_scale) and 0 < velocity_scale <= 1):
            raise ParameterError(f"velocity_scale must be in (0, 1], got {velocity_scale}")
        names = arm.joint_names
        if not (np.all(np.isfinite(arm.lower)) and np.all(np.isfinite(arm.upper))):
            raise ParameterError(f"arm {arm.name}: joint limits must be finite")
        _finite_positive("max_velocity", arm.max_velocity, "rad/s (m/s if prismatic)", names)
        _finite_positive("max_acceleration", arm.max_acceleration, "rad/s² (m/s² if prismatic)", names)
        check_margin(arm, margin)
        self.arm, self.dt, self.margin = arm, float(dt), float(margin)
        inset = margin * arm.per_radian if arm.has_prismatic else margin  # (n,) rad or m
        self.lower = arm.lower + inset
        self.upper = arm.upper - inset
        self.max_velocity = arm.max_velocity * velocity_scale
        self.max_acceleration = arm.max_acceleration.copy()
        ceiling = self.max_velocity * self.dt
        if max_step is None:
            self.max_step = ceiling
        else:
            step = np.broadcast_to(np.asarray(max_step, dtype=float), (arm.n,))
            _finite_positive("max_step", step, "rad (m if prismatic)", names)
            self.max_step = np.minimum(step, ceiling)
        g = arm.gripper
        if g is not None:
            if not (math.isfinite(g.lower) and math.isfinite(g.upper) and math.isfinite(g.max_velocity)):
                raise ParameterError(f"arm {arm.name}: gripper limits must be finite")
            if not g.max_velocity > 0:
                raise ParameterError(f"gripper max_velocity must be positive, got {g.max_velocity} rad/s")
        self._gripper_limits = None if g is None else (g.lower, g.upper, g.max_velocity * velocity_scale * self.dt)
        self._q: NDArray[np.float64] | None = None
        self._v = np.zeros(arm.n)
        self._target = np.full(arm.n, np.nan)
        self._gripper: float | None = None
        self._t = 0.0
        self._seq = 0
        self._issued: GatedCommand | None = None  # the latest command, until a backend takes it
        # the workspace (table, keep-outs, self-collision) on every command: see _keep_in_workspace
        self._screened = checks_anything(arm)
        self._clear = True  # the last command was inside the workspace (a stream that starts outside may leave)
        self._workspace_stop: str | None = None
        self._workspace_stops = 0
        self._clear_ticks = 0  # commands in a row that passed the workspace check

    @property
    def last(self) -> NDArray[np.float64] | None:
        """The last position sent (n,) rad, or None before :meth:`reset`."""
        return None if self._q is None else self._q.copy()

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The commanded joint velocity (n,) rad/s over the last tick."""
        return self._v.copy()

    @property
    def moving(self) -> bool:
        """Whether the last command moved any joint (the commanded velocity is not zero)."""
        return bool(np.any(self._v != 0.0))

    def gripper_at(self, target: float) -> bool:
        """Whether the last gripper command is ``target`` rad (clamped into the gripper's range)."""
        g = self._gripper_limits
        return g is not None and self._gripper is not None and abs(self._gripper - min(max(target, g[0]), g[1])) < 1e-12

    def stopping_point(self) -> NDArray[np.float64]:
        """Where the joints (n,) rad come to rest if they brake now at the acceleration limit (within limits)."""
        if self._q is None:
            raise RuntimeError("SafetyGate.reset(measured joints) must come before stopping_point()")
        v = self._v
        distance = v * v / (2.0 * self.max_acceleration) + np.abs(v) * self.dt / 2.0
        # a joint creeping by less than a picometre a tick is at rest here: chasing a point half its step ahead
        # would halve the step each tick down to rounding and never reach zero
        distance[np.abs(v) * self.dt < _CREEP] = 0.0
        return np.clip(self._q + np.sign(v) * distance, self._low(self._q), self._high(self._q))

    def reset(self, q_measured: ArrayLike, t: float = 0.0, gripper: float | None = None) -> None:
        """Start from the measured joints (n,) rad at rest, at gate time ``t`` s. Refused (RuntimeError) while the
        last command moved the arm: a reset mid-motion would drop the velocity to zero in one tick; brake first
        (:meth:`armctl.motion.controller.Controller.resync` does). A measurement a hair outside the joint limits
        (a servo's overshoot) starts at the limit."""
        if self.moving:
            raise RuntimeError(
                "the gate cannot restart while the arm moves (commanded velocity not zero): bring it to rest first"
            )
        self._restart(q_measured, t, gripper)

    def _restart(self, q_measured: ArrayLike, t: float = 0.0, gripper: float | None = None) -> None:
        """:meth:`reset` without the at-rest check: for a backend whose servos were just told to hold where they
        are (connect, torque on), so that the commanded velocity is zero whatever the gate last sent."""
        q = np.asarray(q_measured, dtype=float)
        if q.shape != (self.arm.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"measured joints must be finite with shape ({self.arm.n},), got {q}")
        if not math.isfinite(t):
            raise ValueError(f"gate time must be finite, got {t}")
        if gripper is not None and not math.isfinite(gripper):
            raise ValueError(f"measured gripper angle must be finite, got {gripper}")
        self._q = np.clip(q, self.arm.lower, self.arm.upper)
        self._target = self._q.copy()
        self._v = np.zeros(self.arm.n)
        g = self._gripper_limits
        self._gripper = None if gripper is None or g is None else min(max(gripper, g[0]), g[1])
        self._t = float(t)
        self._issued = None
        if self._screened:
            # at rest: the configuration alone (and the compiled screen loaded now, not at the first command)
            self._clear = braking_outside(self.arm, self._q, self._v, self.max_acceleration, self.dt) is None
            self._workspace_stop = None

    def _low(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lower clamp: the margin's limit, or where a joint outside it already is (it is not pushed further)."""
        return np.minimum(self.lower, q)

    def _high(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.maximum(self.upper, q)

    def __call__(self, q_desired: ArrayLike, gripper: float | None = None) -> GatedCommand:
        """Gate one tick's desired joints (n,) rad (and gripper angle rad) into the command to send."""
        if self._q is None:
            raise RuntimeError("SafetyGate.reset(measured joints) must come before the first command")
        desired = np.asarray(q_desired, dtype=float)
        if desired.shape != (self.arm.n,) or not np.all(np.isfinite(desired)):
            raise ValueError(f"desired joints must be finite with shape ({self.arm.n},), got {desired}")
        if gripper is not None and not math.isfinite(gripper):
            raise ValueError(f"gripper angle must be finite, got {gripper}")
        dt, q_prev = self.dt, self._q
        low_clamp, high_clamp = self._low(q_prev), self._high(q_prev)
        target = np.clip(desired, self.lower, self.upper)
        distance = target - q_prev
        # one braking-speed evaluation for three distances: to the target, and to each limit
        brake_target, brake_lower, brake_upper = self._braking_speed(
            np.stack([np.abs(distance), q_prev - self.lower, self.upper - q_prev])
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
        q = np.clip(q_prev + np.clip(v, low, high) * dt, low_clamp, high_clamp)
        if self._screened:
            q = self._keep_in_workspace(q_prev, q, low_clamp, high_clamp)
        gripper_cmd = self._gate_gripper(gripper)
        if not np.all(np.isfinite(q)) or np.any(q < low_clamp) or np.any(q > high_clamp):  # pragma: no cover
            raise RuntimeError(f"the gate computed a command outside the limits or not finite: {q}")
        self._v = (q - q_prev) / dt
        self._q = q
        self._target = target
        self._t += dt
        self._seq += 1
        limited = float(np.max(np.abs(q - desired))) > 1e-12 or (
            gripper is not None and gripper_cmd is not None and not math.isclose(gripper_cmd, gripper, abs_tol=1e-12)
        )
        sent = q.copy()
        sent.setflags(write=False)
        command = _make_command(self, sent, self._t, gripper_cmd, bool(limited), self._seq)
        self._issued = command
        return command

    def _redeem(self, command: object) -> tuple[NDArray[np.float64], float | None, int]:
        """What a backend may send for ``command``: the gate's own record of it (joints (n,) rad, gripper rad or
        None, seq), if it is the latest command this gate issued and not yet taken; else :class:`ForgedCommand`.
        Taking it makes it stale: a command is sent once."""
        if not _sealed(command):
            raise ForgedCommand("not a command from a SafetyGate")
        assert isinstance(command, GatedCommand)
        if command._gate is not self:
            raise ForgedCommand("a command from another gate (each arm's backend hands out its own)")
        if command is not self._issued:
            raise ForgedCommand(f"a stale or replayed command (seq {command.seq}; the gate is at {self._seq})")
        assert self._q is not None
        if not np.array_equal(command.q, self._q) or command.gripper != self._gripper:
            raise ForgedCommand("a command changed after it was gated")
        self._issued = None
        return self._q.copy(), self._gripper, self._seq

    @property
    def workspace_stop(self) -> str | None:
        """Why the gate is holding the arm back at the edge of its workspace, or None: where going on would take
        it, in words (the tool ... is 0.4 mm into the table ... at (x, y, z) mm)."""
        return self._workspace_stop

    @property
    def workspace_stops(self) -> int:
        """How many times the gate has stopped a stream at the edge of the workspace: one per stop, not per tick."""
        return self._workspace_stops

    def _keep_in_workspace(
        self,
        q_prev: NDArray[np.float64],
        q: NDArray[np.float64],
        low_clamp: NDArray[np.float64],
        high_clamp: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """``q`` (n,) rad if the arm stays inside its workspace there and on the way to rest from it — every tick
        of braking each joint at its acceleration limit from the velocity ``q`` implies
        (:func:`armctl.motion.collision.braking_outside`) — else the command that brakes from ``q_prev``: the
        next tick of the stop checked a tick earlier, so that every command sent is one that was checked, and a
        stream into the table stops above it within the acceleration limits. A stream whose last command was
        outside (an arm resting on its table) is not held back until it is clear; once clear it stays clear.
        Plans are checked in full first and pass unchanged."""
        if not self._clear:
            self._clear = braking_outside(self.arm, q, np.zeros_like(q), self.max_acceleration, self.dt) is None
            return q
        dt, a = self.dt, self.max_acceleration
        first_out = braking_outside(self.arm, q, (q - q_prev) / dt, a, dt)
        if first_out is None:
            self._clear_ticks += 1
            if self._clear_ticks * dt >= WORKSPACE_RELEASE:
                self._workspace_stop = None
            return q
        self._clear_ticks = 0
        if self._workspace_stop is None:
            self._workspace_stop = workspace_violation(self.arm, first_out)
            self._workspace_stops += 1
        v = self._v
        braked = np.sign(v) * np.maximum(np.abs(v) - a * dt, 0.0)
        return np.clip(q_prev + braked * dt, low_clamp, high_clamp)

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
        lo, hi, step = self._gripper_limits
        target = min(max(gripper, lo), hi)
        if self._gripper is None:  # never measured: nothing to step from, so hold back rather than jump
            return None
        self._gripper = self._gripper + min(max(target - self._gripper, -step), step)
        return self._gripper
