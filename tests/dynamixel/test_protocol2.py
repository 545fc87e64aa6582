"""Tests of armctl.dynamixel.protocol2: packets against the e-Manual's examples and the SDK, stuffing, CRC, the
Sync/Bulk parameter layouts, error decoding."""

from __future__ import annotations

import pytest
from dynamixel_sdk import PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.protocol2 import ErrorCode, HardwareError, Instruction, ReadRequest, WriteSpan

# (packet ID, instruction, params, bytes on the wire) from the e-Manual "DYNAMIXEL Protocol 2.0" examples.
INSTRUCTION_EXAMPLES = [
    (1, Instruction.PING, "", "FF FF FD 00 01 03 00 01 19 4E"),
    (0xFE, Instruction.PING, "", "FF FF FD 00 FE 03 00 01 31 42"),
    (1, Instruction.READ, "84 00 04 00", "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (1, Instruction.WRITE, "74 00 00 02 00 00", "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
    (1, Instruction.REG_WRITE, "68 00 C8 00 00 00", "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E"),
    (1, Instruction.ACTION, "", "FF FF FD 00 01 03 00 05 02 CE"),
    (1, Instruction.FACTORY_RESET, "01", "FF FF FD 00 01 04 00 06 01 A1 E6"),
    (1, Instruction.REBOOT, "", "FF FF FD 00 01 03 00 08 2F 4E"),
    (1, Instruction.CLEAR, "01 44 58 4C 22", "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"),
    (0xFE, Instruction.SYNC_READ, "84 00 04 00 01 02", "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"),
    (
        0xFE,
        Instruction.SYNC_WRITE,
        "74 00 04 00 01 96 00 00 00 02 AA 00 00 00",
        "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
    ),
    (
        0xFE,
        Instruction.BULK_READ,
        "01 90 00 02 00 02 92 00 01 00",
        "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05",
    ),
    (
        0xFE,
        Instruction.BULK_WRITE,
        "01 20 00 02 00 A0 00 02 1F 00 01 00 50",
        "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68",
    ),
    (0xFE, Instruction.FAST_SYNC_READ, "84 00 04 00 03 07 04", "FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2"),
    # The e-Manual prints CRC "20 F2" here, copied from the Fast Sync Read example above; the SDK's own
    # updateCRC gives DA 2D for these bytes, as does ours.
    (
        0xFE,
        Instruction.FAST_BULK_READ,
        "03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00",
        "FF FF FD 00 FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 DA 2D",
    ),
]

# (ID, error, params, bytes) status packets of the same examples.
STATUS_EXAMPLES = [
    (1, 0, "06 04 26", "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),
    (2, 0, "06 04 26", "FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"),
    (1, 0, "A6 00 00 00", "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
    (2, 0, "1F 08 00 00", "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"),
    (1, 0, "", "FF FF FD 00 01 04 00 55 00 A1 0C"),
    (1, 0, "77 00", "FF FF FD 00 01 06 00 55 00 77 00 C3 69"),
    (2, 0, "24", "FF FF FD 00 02 05 00 55 00 24 8B A9"),
]

# Fast Sync Read answer of IDs 3, 7, 4 (Present Position 166, 2079, 1023) and Fast Bulk Read answer.
FAST_SYNC_ANSWER = (
    [(3, 0, "A6 00 00 00"), (7, 0, "1F 08 00 00"), (4, 0, "FF 03 00 00")],
    "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
)
FAST_BULK_ANSWER = (
    [(3, 0, "A6 00 00 00"), (7, 0, "A5 01"), (4, 0, "1F")],
    "FF FF FD 00 FE 14 00 55 00 03 A6 00 00 00 67 A4 00 07 A5 01 24 74 00 04 1F D9 C1",
)


def hx(text: str) -> bytes:
    return bytes.fromhex(text)


@pytest.mark.parametrize("packet_id,instruction,params,wire", INSTRUCTION_EXAMPLES)
def test_instruction_packets_match_emanual(packet_id, instruction, params, wire):
    assert p2.build_instruction(packet_id, instruction, hx(params)) == hx(wire)
    assert p2.parse_instruction(hx(wire)) == p2.InstructionPacket(packet_id, instruction, hx(params))
    raw = hx(wire)
    assert p2.crc16(raw[:-2]) == raw[-2] | raw[-1] << 8


@pytest.mark.parametrize("packet_id,error,params,wire", STATUS_EXAMPLES)
def test_status_packets_match_emanual(packet_id, error, params, wire):
    assert p2.build_status(packet_id, error, hx(params)) == hx(wire)
    status = p2.parse_status(hx(wire))
    assert (status.id, status.error, status.params) == (packet_id, error, hx(params))


@pytest.mark.parametrize("answer", [FAST_SYNC_ANSWER, FAST_BULK_ANSWER])
def test_fast_read_answers_match_emanual(answer):
    segments, wire = answer
    segs = [(i, e, hx(d)) for i, e, d in segments]
    assert p2.build_fast_status(segs) == hx(wire)
    parsed = p2.parse_fast_status(hx(wire), [len(d) for _, _, d in segs])
    assert [(s.id, s.error, s.params) for s in parsed] == segs
    broken = bytearray(hx(wire))
    broken[12] ^= 1  # first segment's data: its own CRC and the packet CRC no longer match
    with pytest.raises(p2.CRCError):
        p2.parse_fast_status(bytes(broken), [len(d) for _, _, d in segs])


def test_crc_check_and_bad_packets():
    raw = bytearray(hx("FF FF FD 00 01 03 00 01 19 4E"))
    raw[-1] ^= 0xFF
    with pytest.raises(p2.CRCError):
        p2.parse_instruction(bytes(raw))
    with pytest.raises(p2.ProtocolError):
        p2.parse_instruction(hx("FF FF FD 00 01 03 00 01 19"))  # short
    with pytest.raises(p2.ProtocolError):
        p2.parse_status(hx("FF FF FD 00 01 03 00 01 19 4E"))  # an instruction, not a status


def test_byte_stuffing():
    assert p2.stuff(hx("FF FF FD")) == hx("FF FF FD FD")
    assert p2.stuff(hx("FF FF FD FD")) == hx("FF FF FD FD FD")
    assert p2.unstuff(hx("FF FF FD FD FD")) == hx("FF FF FD FD")
    # A Write whose data contains the header pattern: Length counts the stuffed byte, CRC covers it.
    packet = p2.build_instruction(1, Instruction.WRITE, hx("74 00 FF FF FD 00"))
    assert packet == hx("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00") + packet[-2:]
    assert p2.crc16(packet[:-2]) == packet[-2] | packet[-1] << 8
    assert p2.parse_instruction(packet).params == hx("74 00 FF FF FD 00")


def test_stuffing_and_crc_agree_with_the_sdk():
    ph = PacketHandler(2.0)
    params = [0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD]
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 0x05, len(params) + 3, 0x00, 0x03] + params + [0, 0]
    stuffed = ph.addStuffing(pkt)
    length = stuffed[5] | stuffed[6] << 8
    crc = ph.updateCRC(0, stuffed, length + 7 - 2)
    ours = p2.build_instruction(5, Instruction.WRITE, bytes(params))
    assert list(ours[:-2]) == stuffed[: length + 5]
    assert ours[-2:] == bytes([crc & 0xFF, crc >> 8])


@settings(deadline=None, database=None, max_examples=150)
@given(st.binary(max_size=64))
def test_stuffing_roundtrip_property(data):
    stuffed = p2.stuff(data)
    assert p2.unstuff(stuffed) == data
    # In the stuffed field, every FF FF FD is followed by the stuffing FD.
    for i in range(len(stuffed) - 2):
        if stuffed[i : i + 3] == b"\xff\xff\xfd" and (i == 0 or stuffed[i - 1 : i + 3] != b"\xff\xff\xfd\xfd"):
            assert stuffed[i + 3 : i + 4] == b"\xfd"


def test_error_and_hardware_error_decoding():
    assert p2.decode_error(0x86) == (ErrorCode.DATA_LIMIT, True)
    assert p2.decode_error(0x07) == (ErrorCode.ACCESS, False)
    assert p2.decode_hardware_error(0) == []
    assert p2.decode_hardware_error(HardwareError.OVERLOAD | HardwareError.INPUT_VOLTAGE) == [
        "input voltage error",
        "overload error",
    ]
    assert p2.decode_hardware_error(0x3D) == [
        "input voltage error",
        "overheating error",
        "motor encoder error",
        "electrical shock error",
        "overload error",
    ]
    assert p2.decode_hardware_error(0x02) == ["bit 1"]


# ------------------------------------------------------------------------------- Sync/Bulk parameters


def test_sync_and_bulk_read_requests_of_the_emanual_examples():
    sync = p2.parse_instruction(hx("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"))
    assert p2.read_requests(sync.instruction, sync.params) == [ReadRequest(1, 132, 4), ReadRequest(2, 132, 4)]
    bulk = p2.parse_instruction(hx("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"))
    assert p2.read_requests(bulk.instruction, bulk.params) == [ReadRequest(1, 144, 2), ReadRequest(2, 146, 1)]
    # an ID read twice in one Bulk Read is read once; malformed parameters are None
    assert p2.read_requests(Instruction.BULK_READ, hx("01 90 00 02 00 01 92 00 01 00")) == [ReadRequest(1, 144, 2)]
    assert p2.read_requests(Instruction.BULK_READ, hx("01 90 00 02")) is None
    assert p2.read_requests(Instruction.SYNC_READ, hx("84 00 04 00")) is None


def test_sync_and_bulk_write_spans_of_the_emanual_examples():
    sync = p2.parse_instruction(hx("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"))
    assert p2.sync_write_spans(sync.params) == [
        WriteSpan(1, 116, hx("96 00 00 00"), 4),
        WriteSpan(2, 116, hx("AA 00 00 00"), 4),
    ]
    bulk = p2.parse_instruction(hx("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68"))
    assert p2.bulk_write_spans(bulk.params) == [WriteSpan(1, 32, hx("A0 00"), 2), WriteSpan(2, 31, hx("50"), 1)]


def test_write_spans_of_short_packets():
    assert p2.sync_write_spans(hx("74 00 04")) == []  # header cut short
    assert p2.sync_write_spans(hx("74 00 00 00 01")) == []  # zero length
    assert p2.sync_write_spans(hx("74 00 04 00 01 96 00 00 00 02 AA")) == [WriteSpan(1, 116, hx("96 00 00 00"), 4)]
    # a Bulk Write that ends inside its last record: that record's data is short of its length
    assert p2.bulk_write_spans(hx("01 20 00 02 00 A0 00 02 1F 00 02 00 50")) == [
        WriteSpan(1, 32, hx("A0 00"), 2),
        WriteSpan(2, 31, hx("50"), 2),
    ]
