"""The virtual bus like a real one: it answers only at its own baud rate (the rate the client set on the pty), and
it can start powered — the servos set up and holding the home pose with torque on, as a real arm after its first
torque-on — or limp."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus, VirtualServoSpec
from armctl.dynamixel.virtual_bus.line_speed import line_speed, set_line_speed
from tests.helpers import load, wait_until


@pytest.fixture
def bus_at_1m():
    with VirtualBus([VirtualServoSpec(1, "XM430-W350"), VirtualServoSpec(2, "XL430-W250")]) as bus:
        yield bus
        assert bus.thread_error is None


def ping_all(port: str, baud: int) -> list[int]:
    """The ids answering a broadcast Ping through the SDK (pyserial) with the port at ``baud``."""
    handler = PortHandler(port)
    assert handler.openPort() and handler.setBaudRate(baud)
    try:
        found, comm = PacketHandler(2.0).broadcastPing(handler)
        return sorted(found) if comm == COMM_SUCCESS else []
    finally:
        handler.closePort()


def test_the_line_speed_a_client_sets_is_read_back_through_the_pty() -> None:
    master, slave = os.openpty()
    try:
        for rate in (57_600, 1_000_000, 4_500_000):  # a B-constant rate and a BOTHER one
            set_line_speed(slave, rate)
            assert line_speed(slave) == rate and line_speed(master) == rate
    finally:
        os.close(master)
        os.close(slave)


def test_the_bus_answers_only_at_its_own_rate(bus_at_1m: VirtualBus) -> None:
    assert ping_all(bus_at_1m.port, 57_600) == []
    assert bus_at_1m.ignored_bytes > 0
    assert ping_all(bus_at_1m.port, 1_000_000) == [1, 2]
    assert ping_all(bus_at_1m.port, 2_000_000) == []


def test_a_bus_at_another_rate_answers_there_and_can_be_told_not_to_check() -> None:
    specs = [VirtualServoSpec(1, "XM430-W350")]
    with VirtualBus(specs, baudrate=57_600) as bus:
        assert ping_all(bus.port, 57_600) == [1] and ping_all(bus.port, 1_000_000) == []
    with VirtualBus(specs, emulate_baud_rate=False) as bus:  # the old behaviour, for a caller that wants it
        assert ping_all(bus.port, 57_600) == [1]


def test_a_powered_bus_holds_the_home_pose_set_up_as_a_first_connect_leaves_it() -> None:
    arm = load("open_manipulator_x")
    smap = ServoMap.from_arm(arm)
    with VirtualBus.from_arm(arm, powered=True) as bus:
        for c in smap.channels:
            s = bus.servo(c.servo_id)
            home = c.to_tick(arm.home[c.index]) if c.index < arm.n else c.to_tick(0.0)
            assert s.read("Torque Enable") == 1, c.label
            assert s.read("Goal Position") == s.read("Present Position") == home, c.label
            assert (s.read("Min Position Limit"), s.read("Max Position Limit")) == c.tick_range
        # connecting finds nothing to write in EEPROM (which it could not, with torque on) and keeps it holding
        with DynamixelBackend(arm, port=bus.port, calibration_file=False) as backend:
            assert backend.eeprom_changes == [] and backend.torque
            np.testing.assert_allclose(backend.read_positions(), arm.home, atol=math.radians(0.1))


@pytest.mark.parametrize("powered", [True, False], ids=["home", "limp"])
def test_on_the_twin_a_powered_arm_holds_home_and_a_limp_one_falls(powered: bool) -> None:
    from armctl.twin.bus_physics import TwinPhysics

    arm = load("wx250s")
    shoulder = ServoMap.from_arm(arm).channel(arm.joints[1].servo.id)
    with TwinPhysics(arm) as physics, VirtualBus.from_arm(arm, physics=physics, powered=powered) as bus:
        t0 = physics.time
        wait_until(lambda: physics.time - t0 > 1.0, "one simulated second", timeout=60)
        moved = abs(shoulder.to_rad(bus.servo(shoulder.servo_id).read("Present Position")))
        if powered:
            assert np.abs(physics.positions() - arm.home).max() < math.radians(0.5)
        else:
            assert moved > math.radians(5), "torque off: the arm falls under gravity"
        assert physics.error is None and bus.thread_error is None


def test_powered_is_the_start_time_torque_on_not_a_jump() -> None:
    """Goal Position equals Present Position when torque comes on: nothing moves afterwards (profile model)."""
    arm = load("open_manipulator_x")
    with VirtualBus.from_arm(arm, powered=True) as bus:
        before = [s.read("Present Position") for s in bus.servos]
        time.sleep(0.2)
        assert [s.read("Present Position") for s in bus.servos] == before
