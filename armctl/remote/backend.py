"""``RemoteBackend``: a served arm as a :class:`~armctl.motion.backend.Backend`, so a local Controller drives it.

The local Controller plans and gates as it would for a local arm; each gated command becomes a streamed target
(:meth:`ArmClient.stream`, stamped with the gate's clock) which the server plays through *its* gate — nothing
on the network side bypasses the server's limits. Each read is a new ``/joint_states`` sample; time is this
machine's monotonic clock and :meth:`wait` paces the loop in real time, as for servos. Connecting takes the
lease (RemoteError kind ``lease`` if another client commands); a server that goes away mid-motion raises
:class:`~armctl.errors.ServerLost` (a BackendError: the CLI exits 1).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from armctl.errors import BackendError, RemoteError
from armctl.model.arm import Arm
from armctl.motion.backend import Backend
from armctl.motion.gate import GatedCommand
from armctl.remote.client import ArmClient, ArmState

__all__ = ["RemoteBackend"]

LATE_RESET = 0.1  # s: a loop this far behind its schedule restarts the schedule instead of rushing


class RemoteBackend(Backend):
    """The arm served as ``name`` (None: the only one) at ``endpoint``; ``arm`` must be the same description
    (its joint names are checked against the server's)."""

    def __init__(
        self,
        arm: Arm,
        endpoint: str | Sequence[str],
        *,
        name: str | None = None,
        client_name: str = "armctl",
        config_file: str | None = None,
        timeout: float = 5.0,
    ) -> None:
        self.arm = arm
        self.endpoint = endpoint
        self.client = ArmClient(endpoint, name, client_name=client_name, config_file=config_file, timeout=timeout)
        self._connected = False
        self._origin = time.monotonic()
        self._next = 0.0
        self._stamp_base = 0.0
        self._last_command_t = -1.0
        self._last_stamp = 0.0
        self._read: ArmState | None = None

    def connect(self) -> None:
        """Find the served arm, check it is this arm, take the lease. Idempotent."""
        if self._connected:
            return
        client = self.client.connect()
        info = client.info
        assert info is not None
        gripper = self.arm.gripper.name if self.arm.gripper is not None else None
        if tuple(info.joints) != self.arm.joint_names or info.gripper != gripper:
            client.close()
            raise BackendError(
                f"the arm served as {info.name!r} is {info.arm!r} with joints {', '.join(info.joints)}, "
                f"not {self.arm.name!r} ({', '.join(self.arm.joint_names)})"
            )
        try:
            client.acquire()
        except RemoteError:
            client.close()
            raise
        self._connected = True
        self._origin = time.monotonic()
        self._next = 0.0

    def close(self) -> None:
        """End the stream (the server holds the last target), give the lease up, disconnect. Idempotent."""
        if not self._connected:
            return
        self._connected = False
        try:
            if self.client.commanding:
                self.client.end_stream()
        except RemoteError:
            pass
        finally:
            self.client.close()

    def _live(self) -> ArmClient:
        if not self._connected:
            raise BackendError(f"remote backend for {self.arm.name} is not connected")
        return self.client

    def read_positions(self) -> NDArray[np.float64]:
        """The joints (n,) rad of the first state sample newer than the last one read (waiting for it, as a
        servo read waits for its answer), so that every read is a new measurement; :attr:`measured_at` is when
        it arrived."""
        self._read = self._live().next_state(self._read)
        self._measured_at = self._read.received_at - self._origin
        return self._read.q.copy()

    def read_gripper(self) -> float | None:
        """The gripper angle (rad) of the sample the last :meth:`read_positions` returned."""
        if self.arm.gripper is None:
            return None
        state = self._read if self._read is not None else self._live().state()
        return state.gripper

    def command_positions(self, command: GatedCommand) -> None:
        """Stream the gated joints (and gripper), stamped on the gate's clock (restarted after a gate reset)."""
        q = self._check_command(command)
        if command.t <= self._last_command_t:  # the gate was reset: continue the stamps from the last one
            self._stamp_base = self._last_stamp
        self._last_command_t = command.t
        self._last_stamp = self._stamp_base + command.t
        self._live().stream(q, command.gripper, t=self._last_stamp, wait=False)
        self._sent()  # the step budget of the next command counts from this one

    def set_torque(self, on: bool) -> None:
        self._live().torque(on)

    def now(self) -> float:
        return time.monotonic() - self._origin

    def wait(self, dt: float) -> None:
        """Sleep until the next period of ``dt`` s is due (real time), checking that the server is alive."""
        if dt < 0:
            raise ValueError(f"cannot wait a negative time ({dt} s)")
        now = self.now()
        self._next += dt
        if now - self._next > LATE_RESET:
            self._next = now
        if self._next > now:
            time.sleep(self._next - now)
        self._live().check()
