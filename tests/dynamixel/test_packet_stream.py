"""Tests of armctl.dynamixel.packet_stream: packets found in a byte stream with garbage, corrupt frames, chunks."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.packet_stream import CorruptPacket, PacketStreamParser, RawPacket
from armctl.dynamixel.protocol2 import Instruction


@settings(deadline=None, database=None, max_examples=100)
@given(
    st.lists(st.tuples(st.integers(0, 252), st.sampled_from(list(Instruction)), st.binary(max_size=20)), max_size=5),
    st.lists(st.binary(max_size=12), min_size=6, max_size=6),
    st.integers(1, 9),
)
def test_stream_parser_resyncs_after_garbage(packets, garbage, chunk):
    stream = bytearray()
    for k, (pid, inst, params) in enumerate(packets):
        stream += garbage[k].replace(b"\xff\xff\xfd", b"")  # garbage that is not itself a header
        stream += p2.build_instruction(pid, inst, params)
    stream += garbage[-1].replace(b"\xff", b"")
    parser = PacketStreamParser()
    found = []
    for i in range(0, len(stream), chunk):
        found += parser.feed(bytes(stream[i : i + chunk]))
    good = [(f.id, f.instruction, f.params) for f in found if isinstance(f, RawPacket)]
    assert good == [(pid, int(inst), params) for pid, inst, params in packets]


def test_stream_parser_reports_corrupt_frame_and_finds_next_packet():
    ping = p2.build_instruction(1, Instruction.PING)
    bad = bytearray(p2.build_instruction(2, Instruction.READ, bytes.fromhex("84 00 04 00")))
    bad[-1] ^= 0x55
    parser = PacketStreamParser()
    found = parser.feed(b"\x00\xff\x13" + bytes(bad) + b"\xff\xff" + ping)
    assert isinstance(found[0], CorruptPacket) and found[0].id == 2
    assert [(f.id, f.instruction) for f in found[1:]] == [(1, Instruction.PING)]
    assert parser.pending == 0
