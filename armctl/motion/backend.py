"""The Backend interface (an ABC): what the controller needs from an arm, real or simulated, in joint radians only; and
:func:`make_backend`, which imports an implementation lazily (``armctl.twin.backend`` needs MuJoCo,
``armctl.dynamixel.backend`` the Dynamixel SDK).

A backend receives only :class:`~armctl.motion.gate.GatedCommand` objects (what the safety gate let through); it keeps
its own clock so the controller can run in lockstep with a simulation or in real time with hardware.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import Enum
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from armctl.motion.gate import GatedCommand

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["Backend", "BackendKind", "make_backend"]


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

    # shared plumbing

    def _check_command(self, command: GatedCommand) -> NDArray[np.float64]:
        """The command's joints, after refusing anything that did not come through the gate."""
        if not isinstance(command, GatedCommand):
            raise TypeError(
                f"{type(self).__name__} accepts only GatedCommand (from SafetyGate), got {type(command).__name__}"
            )
        if command.q.shape != (self.arm.n,):
            raise ValueError(f"command has {command.q.shape} joints, arm {self.arm.name} has {self.arm.n}")
        return command.q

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
