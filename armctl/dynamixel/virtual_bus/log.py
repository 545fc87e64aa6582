"""The bus's packet log: one record per valid instruction packet, and the writes a logged packet carries."""

from __future__ import annotations

from dataclasses import dataclass

from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.protocol2 import Instruction

__all__ = ["LoggedPacket", "WriteRecord", "write_spans"]


@dataclass(frozen=True)
class LoggedPacket:
    """A valid instruction packet seen on the bus (``time`` from ``time.monotonic()``)."""

    time: float
    id: int
    instruction: int
    params: bytes


@dataclass(frozen=True)
class WriteRecord:
    """One servo-addressed write found in the log by :meth:`VirtualBus.writes_to`."""

    time: float
    servo_id: int  # the packet ID for Write/Reg Write (may be 0xFE), the listed ID for Sync/Bulk Write
    instruction: int
    address: int
    data: bytes


def write_spans(pkt: LoggedPacket) -> list[p2.WriteSpan]:
    """The writes one logged packet carries (Write, Reg Write, Sync Write, Bulk Write; [] for other packets)."""
    params = pkt.params
    if pkt.instruction in (Instruction.WRITE, Instruction.REG_WRITE):
        if len(params) < 3:
            return []
        return [p2.WriteSpan(pkt.id, params[0] | params[1] << 8, params[2:], len(params) - 2)]
    if pkt.instruction == Instruction.SYNC_WRITE:
        return p2.sync_write_spans(params)
    if pkt.instruction == Instruction.BULK_WRITE:
        return p2.bulk_write_spans(params)
    return []
