"""Protocol 2.0 packets found in a byte stream fed in arbitrary chunks (the emulated bus's receiving side).

Framing facts (header, length, CRC, stuffing) are :mod:`armctl.dynamixel.protocol2`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from armctl.dynamixel.protocol2 import MIN_LENGTH, crc16, unstuff

__all__ = ["RawPacket", "CorruptPacket", "PacketStreamParser"]


@dataclass(frozen=True)
class RawPacket:
    """A packet found by :class:`PacketStreamParser` with a valid CRC; ``params`` are unstuffed."""

    id: int
    instruction: int
    params: bytes
    raw: bytes = field(repr=False)


@dataclass(frozen=True)
class CorruptPacket:
    """A complete frame whose CRC did not match (the header, ID and length looked valid)."""

    id: int
    raw: bytes = field(repr=False)


class PacketStreamParser:
    """Finds Protocol 2.0 packets in a byte stream fed in arbitrary chunks.

    Garbage before a header is skipped. A header whose reserved byte, ID or length is impossible is treated
    as garbage (one byte is dropped and the search goes on). A frame with a bad CRC is reported as a
    :class:`CorruptPacket` and only its first byte is consumed, so a real packet hidden inside it is still
    found. With ``inter_byte_timeout`` (seconds; the e-Manual gives 1.5 ms for devices) a partial frame is
    dropped when the next chunk arrives later than that.
    """

    def __init__(self, *, max_length: int = 1024, stuffing: bool = True, inter_byte_timeout: float | None = None):
        self._buf = bytearray()
        self._max_length = max_length
        self._stuffing = stuffing
        self._timeout = inter_byte_timeout
        self._last_time: float | None = None
        self.garbage_bytes = 0  # count of bytes skipped while resynchronising

    def reset(self) -> None:
        self._buf.clear()
        self._last_time = None

    @property
    def pending(self) -> int:
        """Bytes buffered but not yet part of a complete packet."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray, now: float | None = None) -> list[RawPacket | CorruptPacket]:
        if self._timeout is not None and now is not None and self._last_time is not None:
            if self._buf and now - self._last_time > self._timeout:
                self.garbage_bytes += len(self._buf)
                self._buf.clear()
        if now is not None:
            self._last_time = now
        self._buf += data
        found: list[RawPacket | CorruptPacket] = []
        buf = self._buf
        while True:
            start = buf.find(b"\xff\xff\xfd")
            if start < 0:
                # Keep a possible partial header at the end.
                keep = 2 if buf.endswith(b"\xff\xff") else 1 if buf.endswith(b"\xff") else 0
                self.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 7:
                break
            packet_id = buf[4]
            length = buf[5] | buf[6] << 8
            if buf[3] != 0x00 or packet_id in (0xFD, 0xFF) or not MIN_LENGTH <= length <= self._max_length:
                self.garbage_bytes += 1
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                break
            frame = bytes(buf[:total])
            expected = frame[-2] | frame[-1] << 8
            if crc16(frame[:-2]) != expected:
                found.append(CorruptPacket(packet_id, frame))
                self.garbage_bytes += 1
                del buf[:1]
                continue
            body = frame[7:-2]
            if self._stuffing:
                body = unstuff(body)
            found.append(RawPacket(packet_id, body[0], bytes(body[1:]), frame))
            del buf[:total]
        return found
