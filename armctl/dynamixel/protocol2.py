"""DYNAMIXEL Protocol 2.0 framing: CRC, byte stuffing, instruction/status packets and a stream parser.

Pure functions and small dataclasses, no I/O. Facts follow the ROBOTIS e-Manual, "DYNAMIXEL Protocol 2.0":

* A packet is ``FF FF FD 00 | ID | LEN_L LEN_H | INST | params... | CRC_L CRC_H``. ``LEN`` counts the
  instruction byte, the (stuffed) parameters and the two CRC bytes. Status packets use instruction ``0x55``
  and carry the error byte as their first parameter.
* CRC-16 with polynomial 0x8005 (x^16 + x^15 + x^2 + 1), initial value 0, no reflection, computed over
  everything from the first header byte to the last parameter byte, *after* byte stuffing.
* Byte stuffing: inside the instruction+parameter field, every ``FF FF FD`` gets an extra ``FD`` appended.
* Fast Sync Read / Fast Bulk Read answers are one status packet with ID 0xFE assembled by all devices, made
  of ``ERR ID DATA... CRC_L CRC_H`` segments; each segment's CRC is the running CRC of the packet so far and
  the last one is the packet CRC. These packets are not byte-stuffed.
* Finding packets in a byte stream is :mod:`armctl.dynamixel.packet_stream`.
* Sync Read/Write parameters: ``ADDR(2) LEN(2)`` then one ID (read) or ``ID DATA(LEN)`` (write) per servo;
  Bulk Read/Write parameters: ``ID ADDR(2) LEN(2)`` (read) or ``ID ADDR(2) LEN(2) DATA(LEN)`` (write) per servo;
  multi-byte fields little-endian (:func:`read_requests`, :func:`sync_write_spans`, :func:`bulk_write_spans`).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from armctl.errors import CRCError, ProtocolError

__all__ = [
    "HEADER",
    "BROADCAST_ID",
    "MAX_ID",
    "MIN_LENGTH",
    "ALERT_BIT",
    "Instruction",
    "ErrorCode",
    "HardwareError",
    "ProtocolError",
    "CRCError",
    "crc16",
    "stuff",
    "unstuff",
    "InstructionPacket",
    "StatusPacket",
    "build_packet",
    "build_instruction",
    "build_status",
    "build_fast_status",
    "parse_instruction",
    "parse_status",
    "parse_fast_status",
    "decode_error",
    "decode_hardware_error",
    "ReadRequest",
    "WriteSpan",
    "read_requests",
    "sync_write_spans",
    "bulk_write_spans",
]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC  # 0..252 are device IDs; 0xFD and 0xFF are never used as IDs
ALERT_BIT = 0x80
_STUFF_PATTERN = b"\xff\xff\xfd"
MIN_LENGTH = 3  # the shortest LEN field: instruction + CRC


class Instruction(enum.IntEnum):
    """Instruction byte values (e-Manual Protocol 2.0, "Instruction")."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    CONTROL_TABLE_BACKUP = 0x20
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class ErrorCode(enum.IntEnum):
    """Error number in bits 0-6 of a status packet's error byte (bit 7 is :data:`ALERT_BIT`)."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07


class HardwareError(enum.IntFlag):
    """Bits of the X-series Hardware Error Status (address 70) and Shutdown (address 63) items."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        reg = byte << 8
        for _ in range(8):
            reg = (reg << 1) ^ 0x8005 if reg & 0x8000 else reg << 1
        table.append(reg & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | Iterable[int], crc: int = 0) -> int:
    """CRC-16/0x8005 of ``data`` continuing from ``crc`` (0 for a new packet)."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ byte) & 0xFF]
    return crc


def stuff(field_bytes: bytes | bytearray) -> bytes:
    """Byte-stuff an instruction+parameter field: each ``FF FF FD`` becomes ``FF FF FD FD``.

    The header that precedes the field in a packet ends in ``FD 00``, so a pattern can never straddle the
    header/field boundary and looking at the field alone is enough.
    """
    out = bytearray()
    for byte in field_bytes:
        out.append(byte)
        if byte == 0xFD and out[-3:] == _STUFF_PATTERN:
            out.append(0xFD)
    return bytes(out)


def unstuff(field_bytes: bytes | bytearray) -> bytes:
    """Undo :func:`stuff`: drop the ``FD`` that follows each ``FF FF FD``."""
    out = bytearray()
    i, n = 0, len(field_bytes)
    while i < n:
        byte = field_bytes[i]
        out.append(byte)
        i += 1
        if byte == 0xFD and out[-3:] == _STUFF_PATTERN and i < n and field_bytes[i] == 0xFD:
            i += 1  # the stuffed byte
    return bytes(out)


def _check_id(packet_id: int) -> None:
    if not 0 <= packet_id <= 0xFF or packet_id in (0xFD, 0xFF):
        raise ValueError(f"invalid packet ID {packet_id}")


def build_packet(
    packet_id: int, instruction: int, params: bytes | Sequence[int] = b"", *, stuffing: bool = True
) -> bytes:
    """Complete packet bytes (header, ID, length, instruction, params, CRC) with byte stuffing."""
    _check_id(packet_id)
    body = bytes([instruction & 0xFF]) + bytes(params)
    if stuffing:
        body = stuff(body)
    length = len(body) + 2
    if length > 0xFFFF:
        raise ValueError("packet too long")
    head = HEADER + bytes([packet_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def build_instruction(packet_id: int, instruction: int, params: bytes | Sequence[int] = b"") -> bytes:
    """Instruction packet bytes."""
    return build_packet(packet_id, instruction, params)


def build_status(packet_id: int, error: int, params: bytes | Sequence[int] = b"") -> bytes:
    """Status packet bytes (instruction 0x55, ``error`` then ``params``)."""
    return build_packet(packet_id, Instruction.STATUS, bytes([error & 0xFF]) + bytes(params))


def build_fast_status(segments: Sequence[tuple[int, int, bytes]]) -> bytes:
    """Fast Sync/Bulk Read status packet for ``[(device_id, error, data), ...]`` in answer order.

    Not byte-stuffed; each segment ends with the running CRC, the last one being the packet CRC.
    """
    if not segments:
        raise ValueError("a fast read answer needs at least one segment")
    length = 1 + sum(len(data) + 4 for _, _, data in segments)
    out = bytearray(HEADER + bytes([BROADCAST_ID, length & 0xFF, length >> 8, Instruction.STATUS]))
    for device_id, error, data in segments:
        out += bytes([error & 0xFF, device_id & 0xFF]) + bytes(data)
        crc = crc16(out)
        out += bytes([crc & 0xFF, crc >> 8])
    return bytes(out)


@dataclass(frozen=True)
class InstructionPacket:
    """A decoded (unstuffed) instruction packet."""

    id: int
    instruction: int
    params: bytes = b""

    def to_bytes(self) -> bytes:
        return build_instruction(self.id, self.instruction, self.params)


@dataclass(frozen=True)
class StatusPacket:
    """A decoded (unstuffed) status packet; ``error`` keeps the alert bit."""

    id: int
    error: int
    params: bytes = b""

    @property
    def error_code(self) -> ErrorCode | int:
        """The error number (bits 0-6); a plain int when it is not one the e-Manual defines."""
        return decode_error(self.error)[0]

    @property
    def alert(self) -> bool:
        return bool(self.error & ALERT_BIT)

    def to_bytes(self) -> bytes:
        return build_status(self.id, self.error, self.params)


def _split(raw: bytes | bytearray, *, stuffing: bool = True) -> tuple[int, int, bytes]:
    """``(id, instruction, params)`` of one complete packet in ``raw``; raises on any defect."""
    raw = bytes(raw)
    if len(raw) < 10 or raw[:4] != HEADER:
        raise ProtocolError("missing FF FF FD 00 header or packet too short")
    length = raw[5] | raw[6] << 8
    if length < MIN_LENGTH:
        raise ProtocolError(f"length field {length} is below the minimum of {MIN_LENGTH}")
    if len(raw) != 7 + length:
        raise ProtocolError(f"length field says {7 + length} bytes, got {len(raw)}")
    expected = raw[-2] | raw[-1] << 8
    actual = crc16(raw[:-2])
    if expected != actual:
        raise CRCError(f"CRC mismatch: packet says 0x{expected:04X}, content gives 0x{actual:04X}")
    body = raw[7:-2]
    if stuffing:
        body = unstuff(body)
    return raw[4], body[0], body[1:]


def parse_instruction(raw: bytes | bytearray) -> InstructionPacket:
    """Decode one complete instruction packet (raises :class:`ProtocolError` / :class:`CRCError`)."""
    packet_id, instruction, params = _split(raw)
    if instruction == Instruction.STATUS:
        raise ProtocolError("this is a status packet")
    return InstructionPacket(packet_id, instruction, params)


def parse_status(raw: bytes | bytearray) -> StatusPacket:
    """Decode one complete (ordinary, stuffed) status packet."""
    packet_id, instruction, params = _split(raw)
    if instruction != Instruction.STATUS or not params:
        raise ProtocolError("not a status packet")
    return StatusPacket(packet_id, params[0], params[1:])


def parse_fast_status(raw: bytes | bytearray, data_lengths: Sequence[int]) -> list[StatusPacket]:
    """Split a Fast Sync/Bulk Read answer into per-device packets; ``data_lengths`` in answer order.

    Checks the packet CRC and every intermediate running CRC.
    """
    packet_id, instruction, body = _split(raw, stuffing=False)
    if packet_id != BROADCAST_ID or instruction != Instruction.STATUS:
        raise ProtocolError("not a fast read status packet")
    raw = bytes(raw)
    out: list[StatusPacket] = []
    pos = 8  # first segment's error byte
    for n in data_lengths:
        end = pos + 2 + n
        if end + 2 > len(raw):
            raise ProtocolError("fast read answer shorter than the requested lengths")
        running = crc16(raw[:end])
        if running != (raw[end] | raw[end + 1] << 8):
            raise CRCError(f"segment CRC mismatch for device {raw[pos + 1]}")
        out.append(StatusPacket(raw[pos + 1], raw[pos], raw[pos + 2 : end]))
        pos = end + 2
    if pos != len(raw):
        raise ProtocolError("fast read answer longer than the requested lengths")
    return out


def decode_error(error: int) -> tuple[ErrorCode | int, bool]:
    """``(error number, alert)`` of a status error byte; an unknown number is returned as a plain int."""
    number = error & 0x7F
    try:
        code: ErrorCode | int = ErrorCode(number)
    except ValueError:
        code = number
    return code, bool(error & ALERT_BIT)


_HW_NAMES: dict[int, str] = {
    HardwareError.INPUT_VOLTAGE: "input voltage error",
    HardwareError.OVERHEATING: "overheating error",
    HardwareError.MOTOR_ENCODER: "motor encoder error",
    HardwareError.ELECTRICAL_SHOCK: "electrical shock error",
    HardwareError.OVERLOAD: "overload error",
}


def decode_hardware_error(value: int) -> list[str]:
    """Names of the bits set in a Hardware Error Status value, lowest bit first (unknown bits as ``bit N``)."""
    return [_HW_NAMES.get(1 << bit, f"bit {bit}") for bit in range(8) if value & (1 << bit)]


# ------------------------------------------------------------------------- Sync/Bulk instruction parameters


class ReadRequest(NamedTuple):
    """One servo's part of a (Fast) Sync or Bulk Read: ``length`` bytes at ``address`` of ``servo_id``."""

    servo_id: int
    address: int
    length: int


class WriteSpan(NamedTuple):
    """One servo's part of a Sync or Bulk Write: ``data`` for ``servo_id`` from ``address`` on. ``length`` is the
    record's declared length; ``data`` is shorter only in a Bulk Write packet that ends early."""

    servo_id: int
    address: int
    data: bytes
    length: int


def read_requests(instruction: int, params: bytes) -> list[ReadRequest] | None:
    """The requests of a (Fast) Sync Read or (Fast) Bulk Read, in packet order, or None when ``params`` are
    malformed. A Bulk Read naming an ID twice reads it once (its first request)."""
    if instruction in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
        if len(params) < 5:
            return None
        address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        return [ReadRequest(sid, address, length) for sid in params[4:]]
    if len(params) < 5 or len(params) % 5:
        return None
    out, seen = [], set()
    for i in range(0, len(params), 5):
        sid = params[i]
        if sid in seen:
            continue  # the same ID cannot be read twice in one Bulk Read
        seen.add(sid)
        out.append(ReadRequest(sid, params[i + 1] | params[i + 2] << 8, params[i + 3] | params[i + 4] << 8))
    return out


def sync_write_spans(params: bytes) -> list[WriteSpan]:
    """The records of Sync Write parameters ([] for a short header or a zero length; a partial last record is left
    out)."""
    if len(params) < 4:
        return []
    address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
    stride = 1 + length
    if length == 0:
        return []
    return [
        WriteSpan(params[i], address, params[i + 1 : i + stride], length)
        for i in range(4, len(params) - length, stride)
    ]


def bulk_write_spans(params: bytes) -> list[WriteSpan]:
    """The records of Bulk Write parameters, in packet order (repeated IDs kept); the last record's ``data`` is
    shorter than its ``length`` when the packet ends early."""
    out, i = [], 0
    while i + 5 <= len(params):
        length = params[i + 3] | params[i + 4] << 8
        out.append(WriteSpan(params[i], params[i + 1] | params[i + 2] << 8, params[i + 5 : i + 5 + length], length))
        i += 5 + length
    return out
