"""The bus's packet log: one record per valid instruction packet, and the writes a logged packet carries."""

from __future__ import annotations

from dataclasses import dataclass

from armctl.dynamixel.protocol2 import Instruction
from armctl.dynamixel.virtual_bus.instructions import _bulk_write_records, _sync_write_records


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


def _write_spans(pkt: LoggedPacket) -> list[tuple[int, int, bytes]]:
    """``[(servo_id, address, data), ...]`` written by one logged packet."""
    params = pkt.params
    if pkt.instruction in (Instruction.WRITE, Instruction.REG_WRITE):
        if len(params) < 3:
            return []
        return [(pkt.id, params[0] | params[1] << 8, params[2:])]
    if pkt.instruction == Instruction.SYNC_WRITE:
        return _sync_write_records(params)
    if pkt.instruction == Instruction.BULK_WRITE:
        return [(sid, address, data) for sid, address, data, _ in _bulk_write_records(params)]
    return []
