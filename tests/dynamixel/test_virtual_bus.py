"""Tests of armctl.dynamixel.virtual_bus: emulated X-series servos answering the real SDK on a pty.

Bus tests go through the real ``dynamixel_sdk`` (PortHandler on ``bus.port``, PacketHandler(2.0)).
The SDK's packet timeout is ``bytes * 0.01 ms + 2 * LATENCY_TIMER(16) + 2`` ~ 34 ms at 1 Mbps, shorter than the
thread stalls these VMs sometimes show, so the port used here stretches it to 250 ms (:class:`PatientPort`) and
transactions that are not about a fault go through :func:`ok`, which retries a timeout. Tests about a timeout
rely on the fault injection, never on slowness.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import termios
import threading
import time

import pytest
import serial
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.control_table import control_table
from armctl.dynamixel.packet_stream import RawPacket
from armctl.dynamixel.protocol2 import ErrorCode, HardwareError, Instruction
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus, VirtualServoSpec
from armctl.errors import ServoError
from armctl.model.arm import OperatingMode
from armctl.model.servos import SERVO_MODELS
from tests.helpers import load

XM = "XM430-W350"
XL = "XL430-W250"
CT = control_table(XM)
A = {name: CT[name].address for name in CT}  # XM430 addresses (the X430/540 tables share them)


# ------------------------------------------------------------------------------------------------ helpers


class PatientPort(PortHandler):
    """PortHandler whose per-packet timeout is at least 250 ms (the SDK recomputes it before every packet)."""

    MIN_TIMEOUT_MS = 250.0

    def setPacketTimeout(self, packet_length):
        super().setPacketTimeout(packet_length)
        self.packet_timeout = max(self.packet_timeout, self.MIN_TIMEOUT_MS)


def ok(fn, *args, tries: int = 3):
    """Call an SDK TxRx function, retrying a timeout/corrupt result; assert success and no error byte."""
    for _ in range(tries):
        result = fn(*args)
        comm = result if isinstance(result, int) else result[-2]
        if comm not in (COMM_RX_TIMEOUT, COMM_RX_CORRUPT):
            break
    comm = result if isinstance(result, int) else result[-2]
    assert comm == COMM_SUCCESS, f"{fn.__name__}{args}: {comm}"
    if not isinstance(result, int):
        assert result[-1] == 0, f"{fn.__name__}{args}: error byte 0x{result[-1]:02X}"
    return result[0] if isinstance(result, tuple) and len(result) == 3 else result


def wait_until(predicate, timeout: float = 3.0, period: float = 0.01) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


@pytest.fixture
def make_bus():
    """Factory: ``bus, port, ph = make_bus(specs, **kwargs)``; everything is closed afterwards."""
    made = []

    def factory(specs, **kwargs):
        bus = VirtualBus(specs, **kwargs).start()
        port = PatientPort(bus.port)
        assert port.openPort() and port.setBaudRate(bus.baudrate)  # the bus answers only at its own rate
        made.append((bus, port))
        return bus, port, PacketHandler(2.0)

    yield factory
    for bus, port in made:
        try:
            port.closePort()
        except Exception:
            pass
        bus.stop()
        assert bus.thread_error is None, repr(bus.thread_error)


@pytest.fixture
def three(make_bus):
    return make_bus([VirtualServoSpec(1, XM), VirtualServoSpec(2, XM, 1000), VirtualServoSpec(3, XL, 3000)])


# --------------------------------------------------------------------------------------- through the SDK


def test_ping_reports_model_number_and_firmware(make_bus):
    specs = [VirtualServoSpec(i, m) for i, m in enumerate(sorted(SERVO_MODELS), start=1)]
    bus, port, ph = make_bus(specs)
    # all pings, then all reads: a retried transaction's late answer (a starved emulator thread) then carries
    # another id than the next request, which the SDK skips (it does not check lengths: a ping's answer would
    # pass for the next Read of the same servo)
    for spec in specs:
        assert ok(ph.ping, port, spec.id) == SERVO_MODELS[spec.model_name].model_number
    for spec in specs:
        assert ok(ph.read1ByteTxRx, port, spec.id, 6) == 48  # Firmware Version
    model, comm, _ = ph.ping(port, 99)
    assert comm == COMM_RX_TIMEOUT


def test_read_write_items_of_each_size(three):
    bus, port, ph = three
    assert ok(ph.read1ByteTxRx, port, 1, A["Return Delay Time"]) == 250
    assert ok(ph.read2ByteTxRx, port, 1, A["Velocity I Gain"]) == 1920
    assert ok(ph.read4ByteTxRx, port, 2, A["Present Position"]) == 1000
    assert ok(ph.read2ByteTxRx, port, 1, A["Present Input Voltage"]) == 120
    assert 25 <= ok(ph.read1ByteTxRx, port, 1, A["Present Temperature"]) <= 35
    ok(ph.write1ByteTxRx, port, 1, A["LED"], 1)
    ok(ph.write2ByteTxRx, port, 1, A["Position P Gain"], 1234)
    ok(ph.write4ByteTxRx, port, 1, A["Profile Velocity"], 321)
    assert ok(ph.read1ByteTxRx, port, 1, A["LED"]) == 1
    assert ok(ph.read2ByteTxRx, port, 1, A["Position P Gain"]) == 1234
    assert ok(ph.read4ByteTxRx, port, 1, A["Profile Velocity"]) == 321
    servo = bus.servo(1)
    assert (servo.read("LED"), servo.read("Position P Gain"), servo.read("Profile Velocity")) == (1, 1234, 321)
    # Signed 4-byte item: Homing Offset -1000 reads back as two's complement; Present Position shifts.
    ok(ph.write4ByteTxRx, port, 2, A["Homing Offset"], (-1000) & 0xFFFFFFFF)
    assert bus.servo(2).read("Homing Offset") == -1000
    assert bus.servo(2).read("Present Position") == 0
    # Multi-item read across a reserved gap returns zeros for the gap (Shutdown 63 .. Torque Enable 64).
    data, comm, err = ph.readTxRx(port, 1, 60, 8)
    assert comm == COMM_SUCCESS and err == 0 and data[3] == 52
    # Reads past the end of the table: access error, no data.
    _, comm, err = ph.readTxRx(port, 1, 700, 4)
    assert comm == COMM_SUCCESS and err == ErrorCode.ACCESS


def test_broadcast_ping_answers_every_servo(three):
    bus, port, ph = three
    bus.remove_servo(2)
    found, comm = ph.broadcastPing(port)
    assert comm == COMM_SUCCESS
    assert found == {1: [1020, 48], 3: [1060, 48]}


def test_sync_write_goal_then_sync_read_converges(three):
    bus, port, ph = three
    goals = {1: 3000, 2: 1500, 3: 1024}
    torque = GroupSyncWrite(port, ph, A["Torque Enable"], 1)
    for i in goals:
        torque.addParam(i, [1])
    assert torque.txPacket() == COMM_SUCCESS
    writer = GroupSyncWrite(port, ph, A["Goal Position"], 4)
    for i, g in goals.items():
        writer.addParam(i, list(g.to_bytes(4, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupSyncRead(port, ph, A["Present Position"], 4)
    for i in goals:
        reader.addParam(i)

    def converged(fast=False):
        result = reader.fastSyncRead() if fast else reader.txRxPacket()
        return result == COMM_SUCCESS and all(
            reader.getData(i, A["Present Position"], 4) == g for i, g in goals.items()
        )

    assert wait_until(converged)
    assert converged(fast=True)
    assert bus.servo(1).read("Moving") == 0
    assert bus.servo(1).read("Moving Status") & ctd.MOVING_STATUS_IN_POSITION
    assert [w.servo_id for w in bus.writes_to("Goal Position")] == [1, 2, 3]


def test_bulk_write_and_bulk_read(three):
    bus, port, ph = three
    writer = GroupBulkWrite(port, ph)
    writer.addParam(1, A["LED"], 1, [1])
    writer.addParam(2, A["Profile Velocity"], 4, list((77).to_bytes(4, "little")))
    writer.addParam(3, A["Position P Gain"], 2, list((500).to_bytes(2, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupBulkRead(port, ph)
    reader.addParam(1, A["LED"], 1)
    reader.addParam(2, A["Profile Velocity"], 4)
    reader.addParam(3, A["Present Position"], 4)
    assert ok(reader.txRxPacket) == COMM_SUCCESS
    assert reader.getData(1, A["LED"], 1) == 1
    assert reader.getData(2, A["Profile Velocity"], 4) == 77
    assert reader.getData(3, A["Present Position"], 4) == 3000
    assert ok(reader.fastBulkRead) == COMM_SUCCESS
    assert (reader.getData(1, A["LED"], 1), reader.getData(2, A["Profile Velocity"], 4)) == (1, 77)
    assert bus.servo(3).read("Position P Gain") == 500


def read_answer(port, n_bytes, timeout=1.0):
    """Raw bytes from the port until ``n_bytes`` arrived (or the timeout)."""
    data = b""
    end = time.monotonic() + timeout
    while len(data) < n_bytes and time.monotonic() < end:
        data += port.readPort(n_bytes - len(data))
    return data


def test_fast_bulk_read_answer_bytes(three):
    # SDK 4.1.0's fastBulkReadRx finds each ID with list.index() in the flat [id, addr, addr, len, len, ...]
    # parameter list, so here (ID 2 equals ID 1's length byte) it loses ID 3. The answer itself is right:
    bus, port, ph = three
    request = bytes([1, 124, 0, 2, 0, 2, 132, 0, 4, 0, 3, 132, 0, 4, 0])
    port.clearPort()
    port.writePort(p2.build_instruction(0xFE, Instruction.FAST_BULK_READ, request))
    answer = read_answer(port, 8 + (2 + 4) + (4 + 4) + (4 + 4))
    parsed = p2.parse_fast_status(answer, [2, 4, 4])
    assert [(s.id, s.error) for s in parsed] == [(1, 0), (2, 0), (3, 0)]
    assert [int.from_bytes(s.params, "little") for s in parsed[1:]] == [1000, 3000]


def test_hardware_error_latches_until_reboot(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    assert bus.raise_hardware_error(1, HardwareError.OVERLOAD) == HardwareError.OVERLOAD
    value, comm, err = ph.read1ByteTxRx(port, 1, A["Hardware Error Status"])
    assert comm == COMM_SUCCESS and value == HardwareError.OVERLOAD and err == p2.ALERT_BIT
    assert p2.decode_hardware_error(value) == ["overload error"]
    assert bus.servo(1).read("Torque Enable") == 0
    # Torque cannot come back: result fail, alert bit still set.
    comm, err = ph.write1ByteTxRx(port, 1, A["Torque Enable"], 1)
    assert (comm, err) == (COMM_SUCCESS, p2.ALERT_BIT | ErrorCode.RESULT_FAIL)
    assert ph.ping(port, 1)[2] == p2.ALERT_BIT  # every status carries the alert
    assert ph.ping(port, 2)[2] == 0
    assert ph.reboot(port, 1)[0] == COMM_SUCCESS  # answered (alert still set) before rebooting
    assert ok(ph.read1ByteTxRx, port, 1, A["Hardware Error Status"]) == 0
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    # A bit not enabled in Shutdown (default 52) is ignored unless forced.
    assert bus.raise_hardware_error(2, HardwareError.INPUT_VOLTAGE) == 0
    assert bus.raise_hardware_error(2, HardwareError.INPUT_VOLTAGE, respect_shutdown=False) == 1


def test_reboot_resets_ram_and_keeps_eeprom(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Return Delay Time"], 10)  # EEPROM
    ok(ph.write1ByteTxRx, port, 1, A["LED"], 1)  # RAM
    ok(ph.write4ByteTxRx, port, 1, A["Profile Velocity"], 50)
    assert ok(ph.reboot, port, 1) is not None
    assert ok(ph.read1ByteTxRx, port, 1, A["Return Delay Time"]) == 10
    assert ok(ph.read1ByteTxRx, port, 1, A["LED"]) == 0
    assert ok(ph.read4ByteTxRx, port, 1, A["Profile Velocity"]) == 0
    assert ok(ph.read4ByteTxRx, port, 1, A["Goal Position"]) == ok(ph.read4ByteTxRx, port, 1, A["Present Position"])


def test_access_errors(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    comm, err = ph.write1ByteTxRx(port, 1, A["Operating Mode"], 4)  # EEPROM with torque on
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.ACCESS)
    assert bus.servo(1).read("Operating Mode") == 3
    comm, err = ph.write4ByteTxRx(port, 1, A["Present Position"], 5)  # read-only
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.ACCESS)
    comm, err = ph.write1ByteTxRx(port, 1, 66, 0)  # reserved address
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.ACCESS)
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 0)
    ok(ph.write1ByteTxRx, port, 1, A["Operating Mode"], 4)
    assert bus.servo(1).read("Operating Mode") == 4
    with pytest.raises(ServoError) as info:
        bus.servo(1).write("Model Number", 7, check=True)
    assert info.value.code == ErrorCode.ACCESS


def test_data_limit_range_and_length_errors(three):
    bus, port, ph = three
    ok(ph.write4ByteTxRx, port, 1, A["Max Position Limit"], 3000)
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    bus.clear_log()
    comm, err = ph.write4ByteTxRx(port, 1, A["Goal Position"], 3500)
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_LIMIT)
    assert bus.servo(1).read("Goal Position") == 2048  # not applied
    assert len(bus.writes_to("Goal Position")) == 1  # the attempt is on the wire
    time.sleep(0.05)
    assert bus.servo(1).read("Present Position") == 2048
    comm, err = ph.write4ByteTxRx(port, 1, A["Goal Velocity"], 5000)
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_LIMIT)
    comm, err = ph.write1ByteTxRx(port, 1, A["LED"], 2)
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_RANGE)
    comm, err = ph.write2ByteTxRx(port, 1, A["Goal Position"], 100)  # 2 bytes of a 4-byte item
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_LENGTH)
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 0)
    comm, err = ph.write1ByteTxRx(port, 1, A["Operating Mode"], 2)  # not an operating mode
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_RANGE)
    # Extended position mode: the position limits no longer apply.
    ok(ph.write1ByteTxRx, port, 1, A["Operating Mode"], 4)
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 10_000)


def test_dropped_reply_times_out_then_recovers(three):
    bus, port, ph = three
    bus.drop_replies(1, servo_id=2)
    assert ph.read4ByteTxRx(port, 1, A["Present Position"])[1] == COMM_SUCCESS  # other servo unaffected
    assert ph.read4ByteTxRx(port, 2, A["Present Position"])[1] == COMM_RX_TIMEOUT
    assert ok(ph.read4ByteTxRx, port, 2, A["Present Position"]) == 1000
    bus.drop_replies(1)
    assert ph.ping(port, 3)[1] == COMM_RX_TIMEOUT
    assert ok(ph.ping, port, 3) == 1060


def test_corrupted_reply_is_rx_corrupt(three):
    bus, port, ph = three
    bus.corrupt_replies(1, servo_id=1)
    assert ph.read4ByteTxRx(port, 1, A["Present Position"])[1] == COMM_RX_CORRUPT
    assert ok(ph.read4ByteTxRx, port, 1, A["Present Position"]) == 2048
    reader = GroupSyncRead(port, ph, A["Present Position"], 4)
    for i in (1, 2, 3):
        reader.addParam(i)
    bus.corrupt_replies(1, servo_id=3)
    assert reader.fastSyncRead() == COMM_RX_CORRUPT
    assert ok(reader.fastSyncRead) == COMM_SUCCESS


def test_removed_servo_times_out_and_restores(three):
    bus, port, ph = three
    bus.remove_servo(2)
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    reader = GroupSyncRead(port, ph, A["Present Position"], 4)
    for i in (1, 2, 3):
        reader.addParam(i)
    assert reader.txRxPacket() == COMM_RX_TIMEOUT
    assert reader.fastSyncRead() in (COMM_RX_TIMEOUT, COMM_RX_CORRUPT)  # the chain stops at ID 2
    comm, _ = ph.write1ByteTxRx(port, 2, A["LED"], 1)
    assert comm == COMM_RX_TIMEOUT and bus.servo(2).read("LED") == 0  # nor does it execute
    bus.restore_servo(2)
    assert ok(ph.ping, port, 2) == 1020
    assert ok(reader.txRxPacket) == COMM_SUCCESS


def test_torque_on_drives_to_goal_position(three):
    bus, port, ph = three
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 1000)  # accepted with torque off ...
    time.sleep(0.05)
    assert ok(ph.read4ByteTxRx, port, 1, A["Present Position"]) == 2048  # ... but nothing moves
    bus.set_present_position_tick(1, 2500)  # turned by hand
    assert ok(ph.read4ByteTxRx, port, 1, A["Present Position"]) == 2500
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    assert wait_until(lambda: bus.servo(1).read("Present Position") == 1000)


def test_profile_velocity_limits_speed(three):
    bus, port, ph = three
    ok(ph.write4ByteTxRx, port, 1, A["Profile Velocity"], 100)  # 22.9 rev/min = 1563 ticks/s
    ok(ph.write4ByteTxRx, port, 1, A["Profile Acceleration"], 50)
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    start = time.monotonic()
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 3048)  # 1000 ticks: ~0.7 s with the ramps
    time.sleep(0.2)
    servo = bus.servo(1)
    travelled = servo.read("Present Position") - 2048
    elapsed = time.monotonic() - start
    assert 20 < travelled < 1563 * elapsed + 5
    assert servo.read("Moving") == 1
    assert servo.read("Moving Status") & ctd.MOVING_STATUS_PROFILE_ONGOING
    assert servo.read("Moving Status") & 0x30 == ctd.MOVING_STATUS_PROFILE_TYPE["trapezoidal"]
    assert 0 < servo.read("Present Velocity") <= 100
    assert wait_until(lambda: servo.read("Moving") == 0)
    assert servo.read("Present Position") == 3048 and servo.read("Present Velocity") == 0


def test_velocity_mode_and_unlimited_profile_uses_no_load_speed(three):
    bus, port, ph = three
    servo = bus.servo(2)
    ok(ph.write1ByteTxRx, port, 2, A["Torque Enable"], 1)
    t0 = time.monotonic()
    ok(ph.write4ByteTxRx, port, 2, A["Goal Position"], 4000)  # Profile Velocity 0: as fast as it goes
    time.sleep(0.1)
    speed = (servo.read("Present Position") - 1000) / (time.monotonic() - t0)
    no_load = SERVO_MODELS[XM].no_load_speed * SERVO_MODELS[XM].ticks_per_rad
    assert speed <= no_load * 1.01
    ok(ph.write1ByteTxRx, port, 2, A["Torque Enable"], 0)
    ok(ph.write1ByteTxRx, port, 2, A["Operating Mode"], 1)
    ok(ph.write1ByteTxRx, port, 2, A["Torque Enable"], 1)
    ok(ph.write4ByteTxRx, port, 2, A["Goal Velocity"], 50)
    p0 = servo.read("Present Position")
    assert wait_until(lambda: servo.read("Present Position") > p0 + 50)
    assert servo.read("Present Velocity") == 50


def test_reg_write_and_action(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    ok(ph.regWriteTxRx, port, 1, A["Goal Position"], 4, list((2100).to_bytes(4, "little")))
    assert bus.servo(1).read("Registered Instruction") == 1
    assert bus.servo(1).read("Goal Position") == 2048
    assert ph.action(port, 1) == COMM_SUCCESS
    # SDK quirk: action() does not wait for the status packet the servo sends; let it arrive and be flushed.
    time.sleep(0.02)
    assert bus.servo(1).read("Registered Instruction") == 0
    assert bus.servo(1).read("Goal Position") == 2100
    # Action with nothing registered: instruction error.
    ph.action(port, 1)
    assert wait_until(lambda: port.getBytesAvailable() >= 11, timeout=1.0)
    status = p2.parse_status(port.readPort(11))
    assert status.error == ErrorCode.INSTRUCTION


def test_status_return_level_and_secondary_id(three):
    bus, port, ph = three
    # The new level applies to the write that sets it (no status for it), so send it TxOnly.
    assert ph.write1ByteTxOnly(port, 1, A["Status Return Level"], 1) == COMM_SUCCESS
    assert wait_until(lambda: bus.servo(1).read("Status Return Level") == 1)
    comm, _ = ph.write1ByteTxRx(port, 1, A["LED"], 1)
    assert comm == COMM_RX_TIMEOUT  # no status for a write ...
    assert ok(ph.read1ByteTxRx, port, 1, A["LED"]) == 1  # ... but it happened, and reads still answer
    assert ph.write1ByteTxOnly(port, 1, A["Status Return Level"], 2) == COMM_SUCCESS
    assert wait_until(lambda: bus.servo(1).read("Status Return Level") == 2)
    # Secondary ID 9 on servos 1 and 2: both act, neither answers.
    for i in (1, 2):
        ok(ph.write1ByteTxRx, port, i, A["Secondary(Shadow) ID"], 9)
    assert ph.write1ByteTxOnly(port, 9, A["Position P Gain"], 0) == COMM_SUCCESS
    comm, _ = ph.write2ByteTxRx(port, 9, A["Position P Gain"], 700)
    assert comm == COMM_RX_TIMEOUT
    assert bus.servo(1).read("Position P Gain") == bus.servo(2).read("Position P Gain") == 700


def test_return_delay_time_is_honoured(make_bus):
    specs = [VirtualServoSpec(i, XM, overrides={"Return Delay Time": 0}) for i in range(1, 7)]
    bus, port, ph = make_bus(specs)
    reader = GroupSyncRead(port, ph, A["Present Position"], 4)
    for i in range(1, 7):
        reader.addParam(i)

    def median_ms():
        samples = []
        for _ in range(15):
            t = time.perf_counter()
            ok(reader.txRxPacket)
            samples.append((time.perf_counter() - t) * 1e3)
        return statistics.median(samples)

    fast = median_ms()
    for i in range(1, 7):
        ok(ph.write1ByteTxRx, port, i, A["Return Delay Time"], 254)  # 508 us each
    slow = median_ms()
    assert slow - fast > 1.5, (fast, slow)  # 6 x 0.508 ms expected


def test_byte_timing_emulation(make_bus):
    bus, port, ph = make_bus(
        [VirtualServoSpec(1, XM, overrides={"Return Delay Time": 0})], baudrate=57_600, emulate_byte_timing=True
    )
    samples = []
    for _ in range(5):
        t = time.perf_counter()
        ok(ph.read4ByteTxRx, port, 1, A["Present Position"])
        samples.append(time.perf_counter() - t)
    # 14-byte instruction + 15-byte status, 10 bits each at 57600 bps = 5.03 ms (a lower bound only).
    assert min(samples) >= 0.0048


def test_bus_watchdog_stops_the_servo(three):
    bus, port, ph = three
    servo = bus.servo(1)
    ok(ph.write4ByteTxRx, port, 1, A["Profile Velocity"], 20)  # slow: 4.58 rev/min
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    ok(ph.write1ByteTxRx, port, 1, A["Bus Watchdog"], 5)  # 100 ms
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 4000)
    # Keep talking to other servos only; ID 1 hears nothing for > 100 ms.
    assert wait_until(lambda: servo.read("Bus Watchdog") == -1, timeout=2.0)
    stopped_at = servo.read("Present Position")
    assert 2048 < stopped_at < 4000
    assert servo.read("Goal Position") == stopped_at
    time.sleep(0.05)
    assert servo.read("Present Position") == stopped_at and servo.read("Moving") == 0
    assert ok(ph.read1ByteTxRx, port, 1, A["Bus Watchdog"]) == 0xFF
    comm, err = ph.write4ByteTxRx(port, 1, A["Goal Position"], 3000)
    assert (comm, err) == (COMM_SUCCESS, ErrorCode.DATA_RANGE)  # goal items are read-only now
    ok(ph.write1ByteTxRx, port, 1, A["Bus Watchdog"], 0)  # clears the error
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 3000)
    assert servo.read("Goal Position") == 3000


def test_indirect_address_maps_present_position(three):
    bus, port, ph = three
    for k in range(4):
        ok(ph.write2ByteTxRx, port, 1, A["Indirect Address 1"] + 2 * k, A["Present Position"] + k)
        ok(ph.write2ByteTxRx, port, 1, A["Indirect Address 1"] + 8 + 2 * k, A["Goal Position"] + k)
    bus.set_present_position_tick(1, 1234)
    assert ok(ph.read4ByteTxRx, port, 1, A["Indirect Data 1"]) == 1234
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    ok(ph.writeTxRx, port, 1, A["Indirect Data 1"] + 4, 4, list((1300).to_bytes(4, "little")))
    assert bus.servo(1).read("Goal Position") == 1300


def test_clear_multi_turn_and_factory_reset(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Operating Mode"], 4)
    bus.set_present_position_tick(1, 10_000)
    ok(ph.clearMultiTurn, port, 1)
    assert ok(ph.read4ByteTxRx, port, 1, A["Present Position"]) == 10_000 % 4096
    ok(ph.write1ByteTxRx, port, 2, A["Return Delay Time"], 3)
    ok(ph.factoryReset, port, 2, 0x01)  # everything but the ID
    assert ok(ph.read1ByteTxRx, port, 2, A["Return Delay Time"]) == 250
    assert ok(ph.read1ByteTxRx, port, 2, A["Baud Rate"]) == 1  # back to the factory 57600 setting


def test_writes_to_and_log(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 2100)
    fault_time = time.monotonic()
    bus.remove_servo(1)
    ok(ph.read4ByteTxRx, port, 2, A["Present Position"])
    assert bus.writes_to("Goal Position", since=fault_time) == []
    assert [w.data for w in bus.writes_to(A["Goal Position"])] == [(2100).to_bytes(4, "little")]
    assert bus.writes_to(A["Goal Position"] + 2)  # any byte of the item
    log = bus.log
    assert [(e.id, e.instruction) for e in log[-3:]] == [
        (1, Instruction.WRITE),
        (1, Instruction.WRITE),
        (2, Instruction.READ),
    ]
    assert log[-1].params == bytes([A["Present Position"], 0, 4, 0])


def test_changing_the_id(three):
    bus, port, ph = three
    ok(ph.write1ByteTxRx, port, 3, A["ID"], 9)  # answered as ID 3, then the servo is ID 9
    assert ph.ping(port, 3)[1] == COMM_RX_TIMEOUT
    assert ok(ph.ping, port, 9) == 1060 and bus.servo(9).model.name == XL


@settings(deadline=None, database=None, max_examples=300)
@given(
    st.sampled_from([0, 1, 2, 7, 0xFE]),
    st.sampled_from(list(Instruction) + [0x07, 0x7F]),
    st.binary(max_size=24),
)
def test_malformed_instructions_never_break_the_emulator(packet_id, instruction, params):
    bus = VirtualBus([VirtualServoSpec(1, XM), VirtualServoSpec(2, XL, 100)])  # not started: drive it directly
    try:
        replies = bus._process(RawPacket(packet_id, int(instruction), params, b""), time.monotonic())
        for reply in replies:
            if reply.data and reply.servo_id is not None:
                assert p2.parse_status(reply.data).id == reply.servo_id
        for i in (1, 2):
            servo = bus.servo(i) if i in bus.ids else None
            if servo is not None:
                assert -(2**31) <= servo.read("Present Position") < 2**31
    finally:
        bus.stop()


def test_close_port_breaks_the_connection(make_bus):
    bus, port, ph = make_bus([VirtualServoSpec(1, XM)])
    assert ok(ph.ping, port, 1) == 1020
    bus.close_port()
    assert bus.port_closed and not bus.running
    with pytest.raises((serial.SerialException, OSError, termios.error)):  # EIO from the hung-up pty
        ph.read4ByteTxRx(port, 1, A["Present Position"])


def test_start_stop_is_clean():
    before = threading.active_count()
    bus = VirtualBus([VirtualServoSpec(1, XM)])
    fds = (bus._master_fd, bus._slave_fd)
    with bus:
        assert bus.running and os.path.exists(bus.port)
        port = PatientPort(bus.port)
        assert port.openPort()
        assert ok(PacketHandler(2.0).ping, port, 1) == 1020
        port.closePort()
    assert not bus.running and threading.active_count() == before
    for fd in fds:
        with pytest.raises(OSError):
            os.fstat(fd)
    bus.stop()  # idempotent
    with pytest.raises(RuntimeError):
        bus.start()


def test_from_arm_builds_every_servo():
    arm = load("wx250s")  # a mirrored second servo on the shoulder, a gripper servo
    joints = list(arm.joints)
    joints[0] = dataclasses.replace(joints[0], servo=dataclasses.replace(joints[0].servo, zero_tick=1900))
    joints[1] = dataclasses.replace(joints[1], servo=dataclasses.replace(joints[1].servo, secondary_zero_tick=2200))
    extended = dataclasses.replace(joints[2].servo, zero_tick=6000, operating_mode=OperatingMode.EXTENDED_POSITION)
    joints[2] = dataclasses.replace(joints[2], servo=extended)
    gripper = dataclasses.replace(arm.gripper, servo=dataclasses.replace(arm.gripper.servo, model=SERVO_MODELS[XL]))
    arm = dataclasses.replace(
        arm, joints=tuple(joints), gripper=gripper, bus=dataclasses.replace(arm.bus, baudrate=57_600)
    )
    smap = ServoMap.from_arm(arm)
    bus = VirtualBus.from_arm(arm)
    try:
        assert bus.ids == sorted(smap.ids) and bus.baudrate == 57_600
        for c in smap.channels:  # every servo at its zero tick: the arm powers up at q = 0
            assert bus.servo(c.servo_id).read("Present Position") == c.zero_tick, c.label
            assert bus.servo(c.servo_id).model is c.model
        shoulder = arm.joints[1].servo
        assert bus.servo(shoulder.secondary_id).read("Present Position") == 2200
        # the wx250s's shadow counts as its primary does (secondary_direction = +1): the opposite reverse bit
        assert (bus.servo(shoulder.id).read("Drive Mode"), bus.servo(shoulder.secondary_id).read("Drive Mode")) == (
            0,
            1,
        )
        assert bus.servo(joints[0].servo.id).read("Goal Position") == 1900
        assert (
            bus.servo(extended.id).read("Operating Mode") == 4
            and bus.servo(extended.id).read("Present Position") == 6000
        )
        assert bus.servo(shoulder.id).read("Operating Mode") == 3
        assert bus.servo(gripper.servo.id).read("Model Number") == 1060
    finally:
        bus.stop()
    bus = VirtualBus.from_arm(dataclasses.replace(arm, gripper=None), baudrate=1_000_000)
    bus.stop()
    assert bus.ids == sorted(set(smap.ids) - {gripper.servo.id}) and bus.baudrate == 1_000_000
    bus = VirtualBus.from_arm(load("planar_2link"))  # no servos: nothing to emulate
    bus.stop()
    assert bus.ids == []


def test_from_arm_with_a_shipped_config():
    from pathlib import Path

    from armctl import load_arm

    configs = sorted((Path(__file__).resolve().parents[2] / "hardware_configs").glob("*.toml"))
    arms = [load_arm(c) for c in configs]
    arms = [a for a in arms if any(j.servo is not None for j in a.joints)]
    if not arms:
        pytest.skip("no config with servos")
    for arm in arms:
        bus = VirtualBus.from_arm(arm)
        try:
            for joint in arm.joints:
                if joint.servo is not None:
                    assert bus.servo(joint.servo.id).read("Present Position") == joint.servo.zero_tick
        finally:
            bus.stop()


class FakePhysics:
    def __init__(self):
        self.ticks = {1: 2048.0}
        self.goals: list[tuple[int, int]] = []
        self.torque: list[tuple[int, bool]] = []

    def read_ticks(self, servo_id):
        return self.ticks[servo_id]

    def write_goal(self, servo_id, tick):
        self.goals.append((servo_id, tick))

    def set_torque(self, servo_id, on):
        self.torque.append((servo_id, on))


def test_physics_hook(make_bus):
    physics = FakePhysics()
    bus, port, ph = make_bus([VirtualServoSpec(1, XM)], physics=physics)
    ok(ph.write1ByteTxRx, port, 1, A["Torque Enable"], 1)
    ok(ph.write4ByteTxRx, port, 1, A["Goal Position"], 2500)
    assert physics.torque == [(1, True)] and physics.goals[-1] == (1, 2500)
    physics.ticks[1] = 2300.0
    assert ok(ph.read4ByteTxRx, port, 1, A["Present Position"]) == 2300
    bus.raise_hardware_error(1, HardwareError.OVERHEATING)
    assert physics.torque[-1] == (1, False)
