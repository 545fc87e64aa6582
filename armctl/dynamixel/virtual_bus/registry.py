"""The servos on the emulated bus: who an instruction addresses (Secondary IDs included), and touching them.

A :class:`ServoRegistry` is what the instruction handlers (:mod:`armctl.dynamixel.virtual_bus.instructions`) work
on; the bus (:mod:`armctl.dynamixel.virtual_bus.bus`) owns it and holds its lock around every call.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.protocol2 import BROADCAST_ID
from armctl.dynamixel.virtual_bus.servo import VirtualServo

__all__ = ["ServoRegistry"]


class ServoRegistry:
    """The bus's servos, in the order they were built (removed ones included: they keep their state)."""

    def __init__(self, servos: Iterable[VirtualServo] = ()) -> None:
        self._servos: list[VirtualServo] = list(servos)

    def add(self, servo: VirtualServo) -> None:
        self._servos.append(servo)

    def __iter__(self) -> Iterator[VirtualServo]:
        return iter(self._servos)

    def __len__(self) -> int:
        return len(self._servos)

    def find(self, servo_id: int) -> VirtualServo | None:
        """The servo whose ID register is ``servo_id``, attached or not, or None."""
        return next((s for s in self._servos if s.id == servo_id), None)

    def attached(self, servo_id: int) -> VirtualServo | None:
        """The servo on the bus whose ID register is ``servo_id``, or None."""
        for s in self._servos:
            if s.attached and s.id == servo_id:
                return s
        return None

    def secondaries(self, servo_id: int) -> list[VirtualServo]:
        """The other servos on the bus whose Secondary(Shadow) ID is ``servo_id``: they act on its instructions,
        silently."""
        if servo_id > p2.MAX_ID:
            return []
        return [s for s in self._servos if s.attached and s.id != servo_id and s.secondary_id == servo_id]

    def targets(self, packet_id: int) -> tuple[VirtualServo | None, list[VirtualServo]]:
        """``(answering servo, silent servos)`` for an instruction sent to ``packet_id`` (broadcast: nobody answers
        on its own behalf and every servo acts, in ID order)."""
        if packet_id == BROADCAST_ID:
            return None, sorted((s for s in self._servos if s.attached), key=lambda s: s.id)
        return self.attached(packet_id), self.secondaries(packet_id)

    def touch(self, servos: Iterable[VirtualServo], now: float) -> None:
        """An instruction for ``servos`` arrived at ``now`` (s): see :meth:`VirtualServo.heard`."""
        for s in servos:
            s.heard(now)
