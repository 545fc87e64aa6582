"""The Backend interface (an ABC): what the controller needs from an arm, real or simulated, in joint radians only; and
:func:`make_backend`, which imports an implementation lazily (``armctl.twin.backend`` needs MuJoCo,
``armctl.dynamixel.backend`` the Dynamixel SDK).

One gate per arm: a connected backend hands out its own :class:`~armctl.motion.gate.SafetyGate`
(:meth:`Backend.safety_gate`), whose state is the arm's last command and measurement, and it accepts only the
latest command that gate issued, once. Every controller, teleop or server on the connection gets that same gate
(a second one asking for another period or margin is refused). The gate restarts from the measured joints at
connect and whenever torque comes on (the servos then hold where they are), and on :meth:`Backend.resync_gate`.

Defence in depth, on the backend's own clock (:meth:`Backend.now`), before anything is sent: every joint (and the
gripper) finite, inside the arm's limits, and within a step budget of max velocity × the time since the last
command actually sent — a bucket holding at most :data:`STEP_BUDGET_PERIODS` control periods plus
:data:`STEP_BUDGET_SLACK` s of motion, so that a tick late by a hiccup may be followed by one early, but no burst
of commands outruns the velocity limit by more than that. A violation is a
:class:`~armctl.errors.BackendError` naming the joint; nothing is sent.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from enum import Enum
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import BackendError, ParameterError
from armctl.motion.gate import ForgedCommand, GatedCommand, SafetyGate
from armctl.text import fmt_joint, fmt_joint_range

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["Backend", "BackendKind", "make_backend", "STEP_BUDGET_PERIODS", "STEP_BUDGET_SLACK", "REST_SPEED"]

STEP_BUDGET_PERIODS = 2.0  # control periods of motion at max velocity a backend lets a command stream run ahead by
STEP_BUDGET_SLACK = 0.01  # s more, for the clock's own jitter
LIMIT_TOLERANCE = 1e-9  # rad: rounding, at the limits
# A command whose every joint moves slower than this is "holding still" for judging a protective stop: a plan's
# last tick carries a few hundredths of a degree per second (a quintic's tail), a stop from there moves nothing.
REST_SPEED = math.radians(1.0)  # rad/s


class Backend(ABC):
    """One arm behind one connection. Use as a context manager: ``with MujocoBackend(arm) as b: ...``."""

    arm: Arm

    @abstractmethod
    def connect(self) -> None:
        """Open the connection and make the arm ready (torque state as configured). Idempotent."""

    @abstractmethod
    def close(self) -> None:
        """Leave the arm in a defined state and release the connection. Idempotent; safe after a failure."""

    @abstractmethod
    def read_positions(self) -> NDArray[np.float64]:
        """Measured joint positions (n,) rad; :attr:`measured_at` says when they were sampled."""

    _measured_at: float = 0.0

    @property
    def measured_at(self) -> float:
        """The backend's clock (s, as :meth:`now`) when the joints last returned by :meth:`read_positions` were
        sampled: for servos, when the read went out (they sample on receipt), not when the answer was taken in,
        so that a process held up between the two still stamps its samples right."""
        return self._measured_at

    @abstractmethod
    def command_positions(self, command: GatedCommand) -> None:
        """Send one gated command (joint positions, and the gripper angle if it carries one)."""

    @abstractmethod
    def set_torque(self, on: bool) -> None:
        """Torque on: hold and track commands. Off: joints go limp (for hand-guiding)."""

    @abstractmethod
    def now(self) -> float:
        """The backend's clock in s (simulated time for a simulation, monotonic wall time for hardware)."""

    @abstractmethod
    def wait(self, dt: float) -> None:
        """Let ``dt`` s of arm time pass: a simulation steps its physics; hardware sleeps."""

    def read_gripper(self) -> float | None:
        """Measured gripper servo angle in rad, or None when the arm has no gripper."""
        return None

    # ------------------------------------------------------------------------------------ the arm's one gate

    _gate: SafetyGate | None = None
    _ref: tuple[NDArray[np.float64], float | None, float] | None = None  # last sent (q, gripper, backend time)
    _budget: NDArray[np.float64] | None = None  # rad of step allowed now, per joint (and the gripper last)
    _last_seq = 0
    last_sent_moving = False  # whether the last command sent moves a joint faster than REST_SPEED
    protective_stops = 0  # protective stops at rest the backend resumed from (each announced in last_notice)
    last_notice = ""

    def _notice(self, text: str) -> None:
        """Count a protective stop resumed from at rest, with its one-line notice (the controller passes it on)."""
        self.protective_stops += 1
        self.last_notice = text

    def recover_from_stop(self) -> str | None:
        """After a :class:`~armctl.errors.WatchdogStop` (the servos stopped themselves mid-motion): wait for the
        arm to come to rest, check that every servo is healthy, clear the stop and restart the gate from the
        measured joints. None when the arm can be commanded again, else why not (a phrase; the fault stays
        latched). A backend without such stops has nothing to recover from."""
        return "this backend has no stop to recover from"

    def safety_gate(self, dt: float, *, margin: float = 0.0) -> SafetyGate:
        """This connection's one :class:`SafetyGate` at period ``dt`` s and ``margin`` rad, started from the
        measured joints: the same gate for every caller. Another period or margin while it exists is a
        :class:`~armctl.errors.ParameterError` (two gates would each believe they know the arm's last command)."""
        gate = self._gate
        if gate is not None:
            if not (math.isclose(gate.dt, dt, rel_tol=1e-12) and math.isclose(gate.margin, margin, abs_tol=1e-15)):
                raise ParameterError(
                    f"arm {self.arm.name} is already driven through a gate at {1.0 / gate.dt:g} Hz with margin "
                    f"{math.degrees(gate.margin):g} deg; one gate per arm: use the same rate and margin"
                )
            return gate
        gate = SafetyGate(self.arm, dt, margin=margin)
        self._gate = gate
        try:
            self.resync_gate(force=True)
        except BaseException:
            self._gate = None  # not started: the next call makes it afresh
            raise
        return gate

    @property
    def gate(self) -> SafetyGate | None:
        """The connection's gate, once :meth:`safety_gate` made it (None before, and after :meth:`close`)."""
        return self._gate

    def resync_gate(self, *, force: bool = False) -> None:
        """Restart the gate from the measured joints and gripper, and take them as the last command sent.
        Refused (:class:`~armctl.errors.BackendError`) while the gate's last command moved the arm, unless
        ``force`` (the servos were just told to hold where they are: connect, torque on)."""
        gate = self._gate
        if gate is None:
            return
        if gate.moving and not force:
            raise BackendError(
                f"arm {self.arm.name}: cannot resync while the last command moves the arm; bring it to rest first"
            )
        q, g = self.read_positions(), self.read_gripper()
        gate._restart(q, gate._t, g)
        self._ref = (np.clip(q, self.arm.lower, self.arm.upper), g, self.now())
        self._budget = self._budget_cap(gate.dt).copy()
        self._last_seq = gate._seq
        self.last_sent_moving = False

    def _drop_gate(self) -> None:
        """Forget the gate (connect, close): its commands are refused from now on."""
        self._gate = self._ref = self._budget = self._pending = None
        self._last_seq = 0
        self.last_sent_moving = False

    def _speed_limits(self) -> NDArray[np.float64]:
        """Max velocity (rad/s) per joint, and the gripper's last when the arm has one."""
        g = self.arm.gripper
        return self.arm.max_velocity if g is None else np.append(self.arm.max_velocity, g.max_velocity)

    def _budget_cap(self, dt: float) -> NDArray[np.float64]:
        """The most step (rad) a command may take ahead of the clock, per joint (and the gripper, last)."""
        return self._speed_limits() * (STEP_BUDGET_PERIODS * dt + STEP_BUDGET_SLACK)

    def _check_command(self, command: GatedCommand) -> NDArray[np.float64]:
        """The joints (n,) rad to send for ``command``: the gate's own record of it, after refusing anything that
        is not the latest command of this connection's gate, and anything non-finite, outside the arm's limits or
        beyond the step budget (see the module docstring). Call :meth:`_sent` once it is sent."""
        return self._accept(command)[0]

    def _accept(self, command: GatedCommand) -> tuple[NDArray[np.float64], float | None]:
        """(joints (n,) rad, gripper rad or None) to send for ``command``; see :meth:`_check_command`."""
        if not isinstance(command, GatedCommand):
            raise TypeError(
                f"{type(self).__name__} accepts only GatedCommand (from its safety_gate()), got {type(command).__name__}"
            )
        gate = self._gate
        if gate is None:
            raise BackendError(f"arm {self.arm.name}: commands come through this connection's safety_gate()")
        try:
            q, gripper, seq = gate._redeem(command)
        except ForgedCommand as exc:
            raise BackendError(f"arm {self.arm.name} refused a command: {exc}; nothing was sent") from None
        arm, names = self.arm, self.arm.joint_names
        if q.shape != (arm.n,):  # pragma: no cover - the gate is this arm's
            raise BackendError(f"command has {q.shape} joints, arm {arm.name} has {arm.n}")
        if seq <= self._last_seq:  # pragma: no cover - the gate's ledger refuses these first
            raise BackendError(f"arm {arm.name} refused a command out of sequence ({seq} after {self._last_seq})")
        bad = ~np.isfinite(q) | (q < arm.lower - LIMIT_TOLERANCE) | (q > arm.upper + LIMIT_TOLERANCE)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise BackendError(
                f"{names[j]}: command {fmt_joint(q[j], arm.prismatic[j], '.3f')} is outside its limits "
                f"{fmt_joint_range(arm.lower[j], arm.upper[j], arm.prismatic[j], '.3f')}; nothing was sent",
                joint=names[j],
            )
        g = arm.gripper
        if (
            gripper is not None
            and g is not None
            and not g.lower - LIMIT_TOLERANCE <= gripper <= g.upper + LIMIT_TOLERANCE
        ):
            raise BackendError(f"{g.name}: command {math.degrees(gripper):.3f} deg is outside its limits", joint=g.name)
        self._check_step(q, gripper, gate.dt)
        return q, gripper

    def _check_step(self, q: NDArray[np.float64], gripper: float | None, dt: float) -> None:
        """Refuse a step beyond the budget max velocity × elapsed time allows (module docstring)."""
        assert self._ref is not None and self._budget is not None
        q_ref, g_ref, t_ref = self._ref
        now = self.now()
        elapsed = max(0.0, now - t_ref)
        budget = np.minimum(self._budget_cap(dt), self._budget + self._speed_limits() * elapsed)
        step = np.abs(q - q_ref)
        if len(budget) > len(q):  # the gripper's step, when both ends are known
            step = np.append(step, 0.0 if gripper is None or g_ref is None else abs(gripper - g_ref))
        over = step > budget + LIMIT_TOLERANCE
        if np.any(over):
            j = int(np.argmax(over))
            gripper_name = self.arm.gripper.name if self.arm.gripper is not None else "gripper"
            name = self.arm.joint_names[j] if j < self.arm.n else gripper_name
            slides = j < self.arm.n and bool(self.arm.prismatic[j])  # the gripper's step is an angle
            raise BackendError(
                f"{name}: command steps {fmt_joint(step[j], slides, '.3f')} {elapsed * 1000:.1f} ms after the last one, "
                f"more than its velocity limit allows ({fmt_joint(budget[j], slides, '.3f')}); nothing was sent",
                joint=name,
            )
        self._pending = (q, g_ref if gripper is None else gripper, now, budget - step)

    _pending: tuple[NDArray[np.float64], float | None, float, NDArray[np.float64]] | None = None

    def _sent(self) -> None:
        """Take the command last accepted as the last one sent (call right after sending it)."""
        pending = self._pending
        if pending is None:
            return
        q, g, now, budget = pending
        self._ref, self._budget, self._pending = (q, g, now), budget, None
        if self._gate is not None:
            self._last_seq = self._gate._seq
            self.last_sent_moving = bool(np.max(np.abs(self._gate._v), initial=0.0) > REST_SPEED)

    def __enter__(self) -> Backend:
        self.connect()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class BackendKind(Enum):
    SIM = "sim"  # the MuJoCo twin, in this process, starting at the home pose
    DYNAMIXEL = "dynamixel"  # servos on a serial port (real, or the virtual bus of `armctl sim-bus`)


def make_backend(arm: Arm, kind: BackendKind | str, **options: Any) -> Backend:
    """A not-yet-connected backend of ``kind`` for ``arm``; ``options`` go to its constructor
    (sim: ``realtime``, ``timestep``; dynamixel: ``port``, ``baudrate``, ...)."""
    kind = BackendKind(kind)
    if kind is BackendKind.SIM:
        from armctl.twin.backend import MujocoBackend

        return MujocoBackend(arm, **options)
    from armctl.dynamixel.backend import DynamixelBackend

    return DynamixelBackend(arm, **options)
