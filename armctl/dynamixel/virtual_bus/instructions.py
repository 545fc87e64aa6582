"""Decoding and answering each Protocol 2.0 instruction on the emulated bus.

:func:`answer` looks up one handler per instruction, ``handler(registry, packet, now) -> replies``; the bus
(:mod:`armctl.dynamixel.virtual_bus.bus`) calls it with its lock held. A handler updates the servos it addresses
in the :class:`~armctl.dynamixel.virtual_bus.registry.ServoRegistry` (Secondary IDs included) and returns the
status packets to send, each with its return delay.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.packet_stream import CorruptPacket, RawPacket
from armctl.dynamixel.protocol2 import BROADCAST_ID, ErrorCode, Instruction
from armctl.dynamixel.virtual_bus.registry import ServoRegistry
from armctl.dynamixel.virtual_bus.servo import FIRMWARE_VERSION, VirtualServo

__all__ = ["Reply", "answer", "answer_corrupt"]


@dataclass(frozen=True)
class Reply:
    """A status packet to send (``data``: b"" for one that is lost, its time still passing), ``delay`` s after
    the previous reply (the servo's Return Delay Time); ``servo_ids`` name the servos of a Fast Read answer."""

    servo_id: int | None  # None for a fast read answer built by several servos
    data: bytes
    delay: float  # return delay before this reply, seconds
    servo_ids: tuple[int, ...] = ()


def answer(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    """The replies to the instruction ``packet`` that arrived at ``now`` (s), having executed it."""
    handler = _HANDLERS.get(packet.instruction)
    if handler is None:
        return _instruction_error(registry, packet.id, now)
    return handler(registry, packet, now)


def answer_corrupt(registry: ServoRegistry, packet: CorruptPacket, now: float) -> list[Reply]:
    """A frame for a servo whose CRC did not match: the servo answers with a CRC error (and executes nothing)."""
    servo = registry.attached(packet.id)
    if servo is None or packet.id == BROADCAST_ID:
        return []
    servo.update(now)
    if not servo.may_answer("write"):
        return []
    return [_status(servo, ErrorCode.CRC)]


def _status(servo: VirtualServo, code: int, params: bytes = b"", *, as_id: int | None = None) -> Reply:
    sid = servo.id if as_id is None else as_id
    return Reply(sid, p2.build_status(sid, servo.error_byte(code), params), servo.return_delay)


def _addressed(registry: ServoRegistry, packet_id: int, now: float) -> tuple[VirtualServo | None, list[VirtualServo]]:
    """``(answering servo, every servo that acts)`` for an instruction sent to ``packet_id``; they are touched."""
    answering, silent = registry.targets(packet_id)
    everyone = ([answering] if answering else []) + silent
    registry.touch(everyone, now)
    return answering, everyone


def _instruction_error(registry: ServoRegistry, packet_id: int, now: float) -> list[Reply]:
    """The instruction error a servo answers to an instruction it does not execute (if it is there to answer)."""
    servo = registry.attached(packet_id)
    if servo is None:
        return []
    registry.touch([servo], now)
    return [_status(servo, ErrorCode.INSTRUCTION)] if servo.may_answer("write") else []


# --------------------------------------------------------------------------------------------- instructions


def _h_ping(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    answering, everyone = _addressed(registry, packet.id, now)
    if packet.id == BROADCAST_ID:
        return [_ping_reply(s) for s in everyone]  # no answering servo: every servo, in ID order
    return [_ping_reply(answering)] if answering else []


def _ping_reply(servo: VirtualServo) -> Reply:
    number = servo.model.model_number
    return _status(servo, ErrorCode.NONE, bytes([number & 0xFF, number >> 8, FIRMWARE_VERSION]))


def _h_read(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    if packet.id == BROADCAST_ID:
        return []  # Read is not executed for the broadcast ID
    answering, _ = _addressed(registry, packet.id, now)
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


def _h_write(registry: ServoRegistry, packet: RawPacket, now: float, register: bool = False) -> list[Reply]:
    answering, everyone = _addressed(registry, packet.id, now)
    if len(packet.params) < 3:
        return [_status(answering, ErrorCode.DATA_LENGTH)] if answering and answering.may_answer("write") else []
    address = packet.params[0] | packet.params[1] << 8
    data = packet.params[2:]
    replies = []
    for servo in everyone:
        is_secondary = servo is not answering and packet.id != BROADCAST_ID
        # A write to ID is answered with the ID the packet was sent to (what the SDK waits for).
        if register:
            code, _ = servo.write_bytes(address, data, now, check=True, apply=False, secondary=is_secondary)
            if not code:
                servo.register_write(address, data)
        else:
            code, _ = servo.write_bytes(address, data, now, check=True, apply=True, secondary=is_secondary)
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, code, as_id=packet.id))
    return replies


def _h_reg_write(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    return _h_write(registry, packet, now, register=True)


def _h_action(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    answering, everyone = _addressed(registry, packet.id, now)
    replies = []
    for servo in everyone:
        done = servo.action(now)
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, ErrorCode.NONE if done else ErrorCode.INSTRUCTION))
    return replies


def _h_reboot(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    answering, everyone = _addressed(registry, packet.id, now)
    replies = []
    if answering is not None and packet.id != BROADCAST_ID and answering.may_answer("write"):
        replies.append(_status(answering, ErrorCode.NONE))  # answered before rebooting
    for servo in everyone:
        servo.reboot(now)
    return replies


def _h_factory_reset(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    option = packet.params[0] if packet.params else 0xFF
    if packet.id == BROADCAST_ID and option == 0xFF:
        return []  # refused by X-series firmware v42+ (e-Manual)
    answering, everyone = _addressed(registry, packet.id, now)
    replies = []
    if answering is not None and packet.id != BROADCAST_ID and answering.may_answer("write"):
        code = ErrorCode.NONE if option in (0xFF, 0x01, 0x02) else ErrorCode.DATA_RANGE
        replies.append(_status(answering, code))
        if code:
            return replies
    for servo in everyone:
        servo.factory_reset(option, now)
    return replies


def _h_clear(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    answering, everyone = _addressed(registry, packet.id, now)
    replies = []
    for servo in everyone:
        code = servo.clear_multi_turn(now) if packet.params == ctd.CLEAR_MULTI_TURN_PARAMS else ErrorCode.DATA_RANGE
        if servo is answering and packet.id != BROADCAST_ID and servo.may_answer("write"):
            replies.append(_status(servo, code))
    return replies


def _broadcast_only(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply] | None:
    """Sync/Bulk instructions must use the broadcast ID; a unicast one gets an instruction error."""
    if packet.id == BROADCAST_ID:
        return None
    return _instruction_error(registry, packet.id, now)


def _h_sync_read(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    refused = _broadcast_only(registry, packet, now)
    if refused is not None:
        return refused
    requests = p2.read_requests(packet.instruction, packet.params)
    if not requests:
        return []
    fast = packet.instruction in (Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ)
    replies: list[Reply] = []
    segments: list[tuple[int, int, bytes]] = []
    chain: list[int] = []
    complete = True
    delay = 0.0
    for sid, address, length in requests:
        servo = registry.attached(sid)
        if servo is not None:
            registry.touch([servo], now)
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
                delay += servo.return_delay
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
    return [Reply(None, full, delay, tuple(chain))]


def _h_sync_write(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    refused = _broadcast_only(registry, packet, now)
    if refused is not None:
        return refused
    records = p2.sync_write_spans(packet.params)
    if sum(1 + len(r.data) for r in records) != len(packet.params) - 4:
        return []  # the records do not fill the packet exactly: nothing is written
    for r in records:
        _write_to(registry, r.servo_id, r.address, r.data, now)
    return []


def _h_bulk_write(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    refused = _broadcast_only(registry, packet, now)
    if refused is not None:
        return refused
    seen = set()
    for r in p2.bulk_write_spans(packet.params):
        if len(r.data) != r.length or r.servo_id in seen:
            continue
        seen.add(r.servo_id)
        _write_to(registry, r.servo_id, r.address, r.data, now)
    return []


def _write_to(registry: ServoRegistry, sid: int, address: int, data: bytes, now: float) -> None:
    """One record of a Sync or Bulk Write: applied by the servo ``sid`` if it is on the bus (no status comes back)."""
    servo = registry.attached(sid)
    if servo is None:
        return
    registry.touch([servo], now)
    servo.write_bytes(address, data, now, check=True, apply=True)


def _h_backup(registry: ServoRegistry, packet: RawPacket, now: float) -> list[Reply]:
    """Control Table Backup is not emulated: answered with an instruction error."""
    if packet.id == BROADCAST_ID:
        return []
    return _instruction_error(registry, packet.id, now)


_HANDLERS: dict[int, Callable[[ServoRegistry, RawPacket, float], list[Reply]]] = {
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
