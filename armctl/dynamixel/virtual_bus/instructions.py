"""Decoding and answering each Protocol 2.0 instruction on the emulated bus.

One handler per instruction, ``handler(bus, packet, now) -> replies``, looked up in :data:`_HANDLERS` by
:meth:`VirtualBus._process <armctl.dynamixel.virtual_bus.bus.VirtualBus._process>` with the bus lock held. A handler updates the
servos it addresses (Secondary IDs included) and returns the status packets to send, each with its return delay.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.protocol2 import BROADCAST_ID, ErrorCode, Instruction
from armctl.dynamixel.virtual_bus.servo import FIRMWARE_VERSION, VirtualServo

if TYPE_CHECKING:
    from armctl.dynamixel.virtual_bus.bus import VirtualBus


@dataclass
class _Reply:
    servo_id: int | None  # None for a fast read answer built by several servos
    data: bytes
    delay: float  # return delay before this reply, seconds
    servo_ids: tuple[int, ...] = ()


def _status(servo: VirtualServo, code: int, params: bytes = b"", *, as_id: int | None = None) -> _Reply:
    sid = servo.id if as_id is None else as_id
    return _Reply(sid, p2.build_status(sid, servo.error_byte(code), params), _rdt(servo))


def _rdt(servo: VirtualServo) -> float:
    return servo._raw("Return Delay Time") * ctd.RETURN_DELAY_UNIT_US * 1e-6


def _addressed(bus: VirtualBus, packet_id: int, now: float) -> tuple[VirtualServo | None, list[VirtualServo]]:
    """``(answering servo, every servo that acts)`` for an instruction sent to ``packet_id``; they are touched."""
    answering, silent = bus._targets(packet_id)
    everyone = ([answering] if answering else []) + silent
    bus._touch(everyone, now)
    return answering, everyone


def _instruction_error(bus: VirtualBus, packet_id: int, now: float) -> list[_Reply]:
    """The instruction error a servo answers to an instruction it does not execute (if it is there to answer)."""
    servo = bus._attached(packet_id)
    if servo is None:
        return []
    bus._touch([servo], now)
    return [_status(servo, ErrorCode.INSTRUCTION)] if servo.may_answer("write") else []


# --------------------------------------------------------------------------------------------- decoding


def _read_requests(packet: p2.RawPacket) -> list[tuple[int, int, int]] | None:
    """``[(id, address, length), ...]`` of a (fast) sync or bulk read, or None when malformed."""
    params = packet.params
    if packet.instruction in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
        if len(params) < 5:
            return None
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        return [(sid, address, length) for sid in params[4:]]
    if len(params) < 5 or len(params) % 5:
        return None
    out, seen = [], set()
    for i in range(0, len(params), 5):
        sid = params[i]
        if sid in seen:
            continue  # the same ID cannot be read twice in one Bulk Read
        seen.add(sid)
        out.append((sid, params[i + 1] | params[i + 2] << 8, params[i + 3] | params[i + 4] << 8))
    return out


def _sync_write_records(params: bytes) -> list[tuple[int, int, bytes]]:
    """``[(id, address, data), ...]`` of Sync Write parameters ([] for a short header or a zero length; a partial
    last record is left out)."""
    if len(params) < 4:
        return []
    address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
    stride = 1 + length
    if length == 0:
        return []
    return [(params[i], address, params[i + 1 : i + stride]) for i in range(4, len(params) - length, stride)]


def _bulk_write_records(params: bytes) -> list[tuple[int, int, bytes, int]]:
    """``[(id, address, data, length), ...]`` of Bulk Write parameters, in packet order (repeated IDs kept); the
    last record's ``data`` is shorter than its ``length`` when the packet ends early."""
    out, i = [], 0
    while i + 5 <= len(params):
        length = params[i + 3] | params[i + 4] << 8
        out.append((params[i], params[i + 1] | params[i + 2] << 8, params[i + 5 : i + 5 + length], length))
        i += 5 + length
    return out


# --------------------------------------------------------------------------------------------- instructions


def _h_ping(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    answering, everyone = _addressed(bus, packet.id, now)
    if packet.id == BROADCAST_ID:
        return [_ping_reply(s) for s in everyone]  # no answering servo: every servo, in ID order
    return [_ping_reply(answering)] if answering else []


def _ping_reply(servo: VirtualServo) -> _Reply:
    number = servo.model.model_number
    return _status(servo, ErrorCode.NONE, bytes([number & 0xFF, number >> 8, FIRMWARE_VERSION]))


def _h_read(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    if packet.id == BROADCAST_ID:
        return []  # Read is not executed for the broadcast ID
    answering, _ = _addressed(bus, packet.id, now)
    if answering is None:
        return []
    if not answering.may_answer("read"):
        return []
    if len(packet.params) != 4:
        return [_status(answering, ErrorCode.DATA_LENGTH)]
    address = packet.params[0] | packet.params[1] << 8
    length = packet.params[2] | packet.params[3] << 8
    code, data = answering.read_bytes(address, length)
    return [_status(answering, code, data)]


def _h_write(bus: VirtualBus, packet: p2.RawPacket, now: float, register: bool = False) -> list[_Reply]:
    answering, everyone = _addressed(bus, packet.id, now)
    if len(packet.params) < 3:
        return [_status(answering, ErrorCode.DATA_LENGTH)] if answering and answering.may_answer("write") else []
    address = packet.params[0] | packet.params[1] << 8
    data = packet.params[2:]
    replies = []
    for servo in everyone:
        is_secondary = servo is not answering and packet.id != BROADCAST_ID
        # A write to ID is answered with the ID the packet was sent to (what the SDK waits for).
        if register:
            code, _ = servo._write(address, data, now, check=True, apply=False, secondary=is_secondary)
            if not code:
                servo.register_write(address, data)
        else:
            code, _ = servo._write(address, data, now, check=True, apply=True, secondary=is_secondary)
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, code, as_id=packet.id))
    return replies


def _h_reg_write(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    return _h_write(bus, packet, now, register=True)


def _h_action(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    answering, everyone = _addressed(bus, packet.id, now)
    replies = []
    for servo in everyone:
        done = servo.action(now)
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, ErrorCode.NONE if done else ErrorCode.INSTRUCTION))
    return replies


def _h_reboot(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    answering, everyone = _addressed(bus, packet.id, now)
    replies = []
    if answering is not None and packet.id != BROADCAST_ID and answering.may_answer("write"):
        replies.append(_status(answering, ErrorCode.NONE))  # answered before rebooting
    for servo in everyone:
        servo.reboot(now)
    return replies


def _h_factory_reset(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    option = packet.params[0] if packet.params else 0xFF
    if packet.id == BROADCAST_ID and option == 0xFF:
        return []  # refused by X-series firmware v42+ (e-Manual)
    answering, everyone = _addressed(bus, packet.id, now)
    replies = []
    if answering is not None and packet.id != BROADCAST_ID and answering.may_answer("write"):
        code = ErrorCode.NONE if option in (0xFF, 0x01, 0x02) else ErrorCode.DATA_RANGE
        replies.append(_status(answering, code))
        if code:
            return replies
    for servo in everyone:
        servo.factory_reset(option, now)
    return replies


def _h_clear(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    answering, everyone = _addressed(bus, packet.id, now)
    replies = []
    for servo in everyone:
        code = servo.clear_multi_turn(now) if packet.params == ctd.CLEAR_MULTI_TURN_PARAMS else ErrorCode.DATA_RANGE
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, code))
    return replies


def _broadcast_only(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply] | None:
    """Sync/Bulk instructions must use the broadcast ID; a unicast one gets an instruction error."""
    if packet.id == BROADCAST_ID:
        return None
    return _instruction_error(bus, packet.id, now)


def _h_sync_read(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    refused = _broadcast_only(bus, packet, now)
    if refused is not None:
        return refused
    requests = _read_requests(packet)
    if not requests:
        return []
    fast = packet.instruction in (Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ)
    replies: list[_Reply] = []
    segments: list[tuple[int, int, bytes]] = []
    chain: list[int] = []
    complete = True
    delay = 0.0
    for sid, address, length in requests:
        servo = bus._attached(sid)
        if servo is not None:
            bus._touch([servo], now)
        if servo is None or not servo.may_answer("read"):
            complete = False
            if fast:
                segments.append((sid, 0, bytes(length)))  # placeholder: the chain breaks here
            continue
        code, data = servo.read_bytes(address, length)
        if fast:
            if code:
                data = bytes(length)
            if complete:
                chain.append(sid)
                delay += _rdt(servo)
            segments.append((sid, servo.error_byte(code), data))
        else:
            replies.append(_status(servo, code, data))
    if not fast:
        return replies
    if not chain:
        return []
    full = p2.build_fast_status(segments)
    if not complete:
        # Servos after a missing one never get their turn: the packet stops short of its length field.
        cut = 8 + sum(len(segments[i][2]) + 4 for i in range(len(chain)))
        full = full[:cut]
    return [_Reply(None, full, delay, tuple(chain))]


def _h_sync_write(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    refused = _broadcast_only(bus, packet, now)
    if refused is not None:
        return refused
    records = _sync_write_records(packet.params)
    if sum(1 + len(data) for _, _, data in records) != len(packet.params) - 4:
        return []  # the records do not fill the packet exactly: nothing is written
    for sid, address, data in records:
        _write_to(bus, sid, address, data, now)
    return []


def _h_bulk_write(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    refused = _broadcast_only(bus, packet, now)
    if refused is not None:
        return refused
    seen = set()
    for sid, address, data, length in _bulk_write_records(packet.params):
        if len(data) != length or sid in seen:
            continue
        seen.add(sid)
        _write_to(bus, sid, address, data, now)
    return []


def _write_to(bus: VirtualBus, sid: int, address: int, data: bytes, now: float) -> None:
    """One record of a Sync or Bulk Write: applied by the servo ``sid`` if it is on the bus (no status comes back)."""
    servo = bus._attached(sid)
    if servo is None:
        return
    bus._touch([servo], now)
    servo._write(address, data, now, check=True, apply=True)


def _h_backup(bus: VirtualBus, packet: p2.RawPacket, now: float) -> list[_Reply]:
    """Control Table Backup is not emulated: answered with an instruction error."""
    if packet.id == BROADCAST_ID:
        return []
    return _instruction_error(bus, packet.id, now)


_HANDLERS: dict[int, Callable[[VirtualBus, p2.RawPacket, float], list[_Reply]]] = {
    Instruction.PING: _h_ping,
    Instruction.READ: _h_read,
    Instruction.WRITE: _h_write,
    Instruction.REG_WRITE: _h_reg_write,
    Instruction.ACTION: _h_action,
    Instruction.FACTORY_RESET: _h_factory_reset,
    Instruction.REBOOT: _h_reboot,
    Instruction.CLEAR: _h_clear,
    Instruction.CONTROL_TABLE_BACKUP: _h_backup,
    Instruction.SYNC_READ: _h_sync_read,
    Instruction.FAST_SYNC_READ: _h_sync_read,
    Instruction.BULK_READ: _h_sync_read,
    Instruction.FAST_BULK_READ: _h_sync_read,
    Instruction.SYNC_WRITE: _h_sync_write,
    Instruction.BULK_WRITE: _h_bulk_write,
}
