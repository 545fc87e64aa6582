"""The attachment rmw_zenoh puts on every sample: sequence number, source timestamp and source GID.

rmw_zenoh_cpp (``attachment_helpers.cpp``) writes it with zenoh-ext's serializer: ``int64`` sequence number,
``int64`` source timestamp (ns since the Unix epoch), then the 16-byte GID as a zenoh-ext sequence — its length
as a LEB128 varint (one byte, ``0x10``) followed by the bytes. All little-endian: 8 + 8 + 1 + 16 = 33 bytes.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass

__all__ = ["ATTACHMENT_SIZE", "GID_SIZE", "Attachment", "gid_for"]

GID_SIZE = 16  # RMW_GID_STORAGE_SIZE on Jazzy
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
_HEAD = struct.Struct("<qqB")


@dataclass(frozen=True)
class Attachment:
    """``sequence`` (int64), ``timestamp_ns`` (int64, ns since the Unix epoch) and ``gid`` (16 bytes)."""

    sequence: int
    timestamp_ns: int
    gid: bytes

    def __post_init__(self) -> None:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(self.gid)}")
        for name in ("sequence", "timestamp_ns"):
            if not -(2**63) <= getattr(self, name) < 2**63:
                raise ValueError(f"{name} must fit in an int64, got {getattr(self, name)}")

    def encode(self) -> bytes:
        """The 33 bytes rmw_zenoh expects."""
        return _HEAD.pack(self.sequence, self.timestamp_ns, GID_SIZE) + bytes(self.gid)

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        """Parse an attachment; ValueError unless it is exactly the 33-byte layout."""
        if len(data) != ATTACHMENT_SIZE:
            raise ValueError(f"an rmw_zenoh attachment has {ATTACHMENT_SIZE} bytes, got {len(data)}")
        sequence, timestamp_ns, length = _HEAD.unpack_from(data)
        if length != GID_SIZE:
            raise ValueError(f"attachment GID length is {length}, expected {GID_SIZE}")
        return cls(sequence, timestamp_ns, bytes(data[_HEAD.size :]))


def gid_for(liveliness_key: str) -> bytes:
    """A 16-byte GID for the entity announced by ``liveliness_key``. rmw_zenoh hashes that same key (with
    XXH3-128); a GID only has to be unique per entity, so BLAKE2b-128 of it serves."""
    return hashlib.blake2b(liveliness_key.encode(), digest_size=GID_SIZE).digest()
