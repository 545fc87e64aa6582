"""armctl.dynamixel.preflight: a joint's two servos must count ticks as the servo map says, judged from their Drive
Mode reverse bits (address 10, bit 0), and the emulated bus reports Present Position reversed when the bit is set,
with the profile model and with the twin behind it. Through the real dynamixel-sdk on the pty (the backends get a
few more retries than the default: a loaded machine can hold up the emulator past a ping's timeout)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import numpy as np
import pytest

from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.errors import BackendError
from tests.helpers import GOAL_POSITION, TORQUE_ENABLE, SdkReader, load, wait_until

DRIVE_MODE = 10  # X-series control table, EEPROM


@pytest.fixture(params=["profile", "twin"])
def wx250s_bus(request: pytest.FixtureRequest) -> Iterator[tuple[VirtualBus, object]]:
    """The wx250s's servos as Interbotix ships them (each shadow with the opposite reverse bit of its primary),
    limp at q = 0, with the profile model or the twin behind them; and the twin (or None)."""
    arm = load("wx250s")
    physics = None
    if request.param == "twin":
        from armctl.twin.bus_physics import TwinPhysics

        physics = TwinPhysics(arm, q0=np.zeros(arm.n))
    try:
        with VirtualBus.from_arm(arm, physics=physics) as bus:
            yield bus, physics
            assert bus.thread_error is None
    finally:
        if physics is not None:
            physics.close()


def test_the_factory_shadows_connect_and_turn_with_their_primaries(wx250s_bus) -> None:
    bus, physics = wx250s_bus
    arm = load("wx250s")
    reader = SdkReader(bus.port, [2, 3, 4, 5])
    try:
        bits = {}
        for sid in (2, 3, 4, 5):
            data, comm, _ = reader.packets.readTxRx(reader.port, sid, DRIVE_MODE, 1)
            assert comm == 0
            bits[sid] = data[0] & 1
    finally:
        reader.close()
    assert bits == {2: 0, 3: 1, 4: 0, 5: 1}  # the Interbotix wx250s.yaml Drive_Mode
    with DynamixelBackend(arm, port=bus.port, calibration_file=False, retries=5) as backend:
        assert not any("Drive Mode" in change for change in backend.eeprom_changes)  # the bits are left alone
        assert backend.torque
        if physics is None:  # (the limp twin sags for as long as the connect takes)
            np.testing.assert_allclose(backend.read_positions(), np.zeros(arm.n), atol=math.radians(0.1))


def test_a_shadow_that_would_fight_its_primary_is_refused_at_connect(wx250s_bus) -> None:
    bus, _ = wx250s_bus
    arm = load("wx250s")
    bus.servo(3).write("Drive Mode", 0)  # the shoulder's shadow reset to the factory Drive Mode
    bus.clear_log()
    with pytest.raises(BackendError) as caught:
        DynamixelBackend(arm, port=bus.port, calibration_file=False, retries=5).connect()
    message = str(caught.value)
    assert "\n" not in message
    for words in ("servo 3 (shoulder, secondary)", "servo 2 (shoulder)", "would fight", "secondary_direction = -1"):
        assert words in message, message
    assert "Drive Mode bit 0 of servo 3 := 1" in message
    assert caught.value.servo_id == 3
    assert bus.writes_to("Torque Enable") == [] and bus.writes_to("Drive Mode") == []  # nothing set, nothing moved
    assert bus.servo(3).read("Torque Enable") == 0
    # the config told the truth instead: the same servos connect
    joints = list(arm.joints)
    joints[1] = dataclasses.replace(joints[1], servo=dataclasses.replace(joints[1].servo, secondary_direction=-1))
    mirrored = dataclasses.replace(arm, joints=tuple(joints))
    with DynamixelBackend(mirrored, port=bus.port, calibration_file=False, torque=False, retries=5) as backend:
        assert backend.connected


def test_the_reverse_bit_reverses_present_position_and_goals(wx250s_bus) -> None:
    """Writing Drive Mode bit 0 mirrors Present Position about the Homing Offset (0 here), within one turn in
    Position Control Mode (as Interbotix's reversed shadows read 819 ~ 3345 like their primaries), and a goal is
    then understood in the reversed sense: a goal above the present position turns the shaft the other way."""
    bus, physics = wx250s_bus
    arm = load("wx250s")
    waist = ServoMap.from_arm(arm).channel(1)
    reader = SdkReader(bus.port, [1])
    try:
        before = reader.read()[2][1][0]
        reader.write(1, DRIVE_MODE, 1, 1)
        after = reader.read()[2][1][0]
        assert abs(after - (-before) % 4096) <= 1, (before, after)  # the twin's limp waist may drift a tick
        reader.write(1, GOAL_POSITION, after + 200, 4)
        reader.write(1, TORQUE_ENABLE, 1, 1)
        wait_until(lambda: abs(reader.read()[2][1][0] - (after + 200)) <= 3, "the waist at its goal", timeout=30)
        if physics is not None:  # the twin's waist turned by -200 ticks in the config's sense
            assert physics.positions()[0] == pytest.approx(waist.to_rad(before - 200), abs=math.radians(0.5))
        reader.write(1, TORQUE_ENABLE, 0, 1)
        reversed_ = reader.read()[2][1][0]
        reader.write(1, DRIVE_MODE, 0, 1)  # back: the reading is the config's again (-200 from the start)
        back = reader.read()[2][1][0]
        assert abs(back - (-reversed_) % 4096) <= 2 and abs(back - (before - 200)) <= 20, (reversed_, back)
    finally:
        reader.close()
