"""A fast in-memory Backend for gate tests: perfect servos on a simulated clock, recording every command it sends.

Torque off makes the arm limp (:meth:`StubBackend.sag` moves it, as gravity or a hand would); torque on holds the
present pose (goal := present) and restarts the backend's gate, like the real backends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

import armctl
from armctl.errors import BackendError
from armctl.motion.backend import Backend
from armctl.motion.gate import GatedCommand


class StubBackend(Backend):
    """Servos that reach each goal by the next tick. ``sent``: (backend time s, q (n,) rad, gripper rad or None,
    torque on) of every command sent; ``torque_on_at``: (backend time s, the pose (n,) rad held) of every torque on."""

    def __init__(self, arm: armctl.Arm) -> None:
        self.arm = arm
        self._connected = False
        self._clock = 0.0
        self._q = arm.home.copy()
        self._goal = self._q.copy()
        g = arm.gripper
        self._grip = None if g is None else g.open
        self._grip_goal = self._grip
        self._torque = True
        self.sent: list[tuple[float, NDArray[np.float64], float | None, bool]] = []
        self.torque_on_at: list[tuple[float, NDArray[np.float64]]] = []

    def connect(self) -> None:
        if not self._connected:
            self._drop_gate()
            self._connected = True

    def close(self) -> None:
        self._connected = False
        self._drop_gate()

    def _live(self) -> None:
        if not self._connected:
            raise BackendError("stub backend is not connected")

    def read_positions(self) -> NDArray[np.float64]:
        self._live()
        self._measured_at = self._clock
        return self._q.copy()

    def read_gripper(self) -> float | None:
        return self._grip

    def command_positions(self, command: GatedCommand) -> None:
        self._live()
        q, gripper = self._accept(command)
        self._sent()
        self.sent.append((self._clock, q.copy(), gripper, self._torque))
        self._goal = q.copy()
        if gripper is not None:
            self._grip_goal = gripper

    def set_torque(self, on: bool) -> None:
        self._live()
        if on == self._torque:
            return
        self._torque = on
        if on:
            self._goal, self._grip_goal = self._q.copy(), self._grip
            self.torque_on_at.append((self._clock, self._q.copy()))
            self.resync_gate(force=True)

    def now(self) -> float:
        self._live()
        return self._clock

    def wait(self, dt: float) -> None:
        self._live()
        if dt < 0:
            raise ValueError("negative wait")
        self._clock += dt
        if self._torque:
            self._q = self._goal.copy()
            self._grip = self._grip_goal

    def sag(self, delta: NDArray[np.float64]) -> None:
        """Move the limp arm by ``delta`` (n,) rad (within its limits): gravity, or a hand."""
        if self._torque:
            raise RuntimeError("only a limp arm sags")
        self._q = np.clip(self._q + delta, self.arm.lower, self.arm.upper)
