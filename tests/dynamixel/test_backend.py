"""DynamixelBackend through the real dynamixel_sdk and pyserial, over the virtual bus's pty.

Timing: these machines sometimes stall a thread for 30-55 ms, longer than the SDK's 34 ms packet timeout. The
backend retries, so no test here depends on an exact retry count or on slowness: timeouts come from the bus's
fault injection only, and timing assertions leave room for one stall.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")

import armctl
from armctl.dynamixel import backend as dxl
from armctl.dynamixel.backend import CloseAction, DynamixelBackend, Feedback, LatencyTimerWarning
from armctl.dynamixel.calibration import Calibration
from armctl.dynamixel.hints import Hint
from armctl.dynamixel.link import Link, usb_latency_timer
from armctl.dynamixel.protocol2 import HardwareError, Instruction
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.units import profile_units
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.errors import BackendError, CommunicationError, PortLost
from armctl.model.arm import OperatingMode
from armctl.model.servos import SERVO_MODELS
from armctl.model.workspace import Workspace
from tests.backend_contract import CONTROL_DT, BackendContract
from tests.helpers import load

TICKS_PER_RAD = 4096 / (2 * math.pi)


# ------------------------------------------------------------------------------------------------ helpers


@pytest.fixture
def rig():
    """Factory: ``bus, backend = rig(arm, physics=None, connect=True, **backend_options)``; all closed after."""
    made = []

    def factory(arm, *, physics=None, connect=True, bus_arm=None, **options):
        bus = VirtualBus.from_arm(bus_arm or arm, physics=physics).start()
        options.setdefault("calibration_file", False)
        options.setdefault("watchdog", 0.1)  # the watchdog tests below time 100 ms silences
        backend = DynamixelBackend(arm, port=bus.port, **options)
        made.append((bus, backend, physics))
        if connect:
            backend.connect()
        return bus, backend

    yield factory
    for bus, backend, physics in made:
        backend.close()
        bus.stop()
        if physics is not None:
            physics.close()
        assert bus.thread_error is None, repr(bus.thread_error)


def drive(backend, target, seconds, gripper=None, dt=CONTROL_DT):
    gate = backend.safety_gate(dt)
    for _ in range(int(round(seconds / dt))):
        backend.command_positions(gate(target, gripper))
        backend.wait(dt)


def silent_since(bus, t):
    """The instruction packets the bus received after ``t`` (monotonic s)."""
    return [p for p in bus.log if p.time > t]


def first_write(bus, item, servo_id, data=None):
    """Index in the bus log of the first packet that writes ``item`` (with ``data``) to ``servo_id``."""
    records = bus.writes_to(item, servo_id)
    assert records, f"nothing wrote {item} to servo {servo_id}"
    record = next(r for r in records if data is None or r.data == data)
    for k, packet in enumerate(bus.log):
        if packet.time == record.time and packet.instruction == record.instruction and (record.data in packet.params):
            return k
    raise AssertionError("record not in the log")


def replace_servo(arm, index, **changes):
    joints = list(arm.joints)
    joints[index] = dataclasses.replace(joints[index], servo=dataclasses.replace(joints[index].servo, **changes))
    return dataclasses.replace(arm, joints=tuple(joints))


def assert_halted(backend, bus, t_fault):
    """After a fault: every call refuses and nothing at all reaches the bus, close() included."""
    for call in (
        lambda: backend.command_positions((backend.gate or backend.safety_gate(CONTROL_DT))(backend.arm.home)),
        backend.read_positions,
        lambda: backend.set_torque(False),
        lambda: backend.wait(0.01),
        backend.read_gripper,
    ):
        with pytest.raises(BackendError, match="halted after a fault"):
            call()
    backend.close()
    backend.close()
    time.sleep(0.02)
    assert silent_since(bus, t_fault) == []
    assert bus.writes_to("Goal Position", since=t_fault) == []


# ----------------------------------------------------------------------------------------- the contract


class TestDynamixelContract(BackendContract):
    """The backend contract, on the MuJoCo twin behind the virtual bus (real time: 2 s to settle, where the
    twin needs about 1.2 s)."""

    settle_time = 2.0

    @pytest.fixture(autouse=True)
    def _buses(self):
        self._made = []
        yield
        for bus, physics in self._made:
            bus.stop()
            physics.close()
            assert bus.thread_error is None and physics.error is None

    def make_backend(self, arm: armctl.Arm) -> DynamixelBackend:
        from armctl.twin.bus_physics import TwinPhysics

        physics = TwinPhysics(arm)
        bus = VirtualBus.from_arm(arm, physics=physics).start()
        self._made.append((bus, physics))
        return DynamixelBackend(arm, port=bus.port, calibration_file=False)


# --------------------------------------------------------------------------------------- connect / setup


def test_connect_sets_up_every_servo(rig):
    arm = load("wx250s")
    bus, backend = rig(arm, connect=False)
    t0 = time.monotonic()
    backend.connect()
    smap = backend.servo_map
    assert backend.connected and backend.torque and backend.fault is None
    for c in smap.channels:
        s = bus.servo(c.servo_id)
        assert s.read("Operating Mode") == 3 and s.read("Return Delay Time") == 0
        assert (s.read("Min Position Limit"), s.read("Max Position Limit")) == c.tick_range
        limits = (
            (arm.max_velocity[c.index], arm.max_acceleration[c.index])
            if c.index < arm.n
            else (arm.gripper.max_velocity, 4 * arm.gripper.max_velocity)
        )
        assert (s.read("Profile Velocity"), s.read("Profile Acceleration")) == profile_units(*limits)
        # the Bus Watchdog is armed with the first command (planning after connect cannot starve it)
        assert s.read("Bus Watchdog") == 0 and s.read("Torque Enable") == 1
        # joint servos get the feed-forward gains (non-zero), the gripper keeps the factory 0
        gains = (s.read("Feedforward 1st Gain"), s.read("Feedforward 2nd Gain"))
        assert gains == (backend.feedforward_gains()[c.servo_id] if c.index < arm.n else (0, 0))
        assert all(gains) == (c.index < arm.n)
        # no jump: Goal Position was set to the present position before torque came on
        goals = bus.writes_to("Goal Position", c.servo_id, since=t0)
        torque = [w for w in bus.writes_to("Torque Enable", c.servo_id, since=t0) if w.data == b"\x01"]
        assert goals and torque
        assert first_write(bus, "Goal Position", c.servo_id) < first_write(bus, "Torque Enable", c.servo_id, b"\x01")
        assert int.from_bytes(goals[0].data, "little", signed=True) == c.zero_tick == s.read("Present Position")
    assert any("Min Position Limit" in change for change in backend.eeprom_changes)
    # the shadow counts as its primary does (secondary_direction = +1): the same limits, Interbotix's own 819 ~ 3345
    assert smap.channel(3).tick_range == smap.channel(2).tick_range == (819, 3345)
    np.testing.assert_allclose(backend.read_positions(), np.zeros(arm.n))
    n = len(bus.log)
    backend.connect()  # idempotent: nothing new on the bus
    assert len(bus.log) == n


def test_commanded_pose_arrives_in_ticks_as_the_servo_map_says(rig):
    arm = load("wx250s")
    # shoulder: primary 2, secondary 3 counting against it (the default of a mirrored servo with the same Drive Mode)
    arm = replace_servo(arm, 1, zero_tick=2200, secondary_zero_tick=1900, secondary_direction=-1)
    arm = replace_servo(arm, 2, direction=-1)  # elbow turns the other way: primary 4, secondary 5 still +1
    bus, backend = rig(arm)
    target = np.radians([20.0, 15.0, -25.0, 30.0, 10.0, -40.0])
    grip = math.radians(30.0)
    drive(backend, target, 1.2, gripper=grip)

    def goal(i):
        return bus.servo(i).read("Goal Position")

    def ticks(q, zero, sign):
        return round(zero + sign * q * TICKS_PER_RAD)

    assert goal(1) == ticks(target[0], 2048, 1)
    assert goal(2) == ticks(target[1], 2200, 1) and goal(3) == ticks(target[1], 1900, -1)
    assert goal(4) == ticks(target[2], 2048, -1) and goal(5) == ticks(target[2], 2048, 1)
    assert goal(6) == ticks(target[3], 2048, 1) and goal(8) == ticks(target[5], 2048, 1)
    assert goal(9) == ticks(grip, 2048, 1)
    # present positions converge and read back in radians
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and np.abs(backend.read_positions() - target).max() > 1.5 / TICKS_PER_RAD:
        backend.wait(0.02)
    np.testing.assert_allclose(backend.read_positions(), target, atol=1.5 / TICKS_PER_RAD)
    assert backend.read_gripper() == pytest.approx(grip, abs=1.5 / TICKS_PER_RAD)
    # one Sync Write of Goal Position per command, one Sync Read per read
    gate = backend.safety_gate(CONTROL_DT)
    t = time.monotonic()  # after an answered read: everything sent before is in the log
    backend.command_positions(gate(target))
    backend.read_positions()
    packets = silent_since(bus, t)
    assert [p.instruction for p in packets] == [Instruction.SYNC_WRITE, Instruction.SYNC_READ]


def test_wrong_model_and_missing_id_in_one_error(rig):
    arm = load("open_manipulator_x")
    on_bus = replace_servo(arm, 3, model=SERVO_MODELS["XL430-W250"])
    bus, backend = rig(arm, bus_arm=on_bus, connect=False)
    bus.remove_servo(13)
    with pytest.raises(BackendError) as info:
        backend.connect()
    text = str(info.value)
    assert "missing" in text and "servo 13 (joint3)" in text
    assert "wrong model" in text and "servo 14 (joint4) is XL430-W250" in text and "XM430-W350" in text
    assert not backend.connected
    assert [p for p in bus.log if p.instruction != Instruction.PING] == []  # nothing but pings was sent
    with Link(bus.port):  # the port was released
        pass


def test_eeprom_limits_that_disagree_are_written_with_torque_off(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, connect=False)
    bus.servo(12).write("Max Position Limit", 3000)
    backend.connect()
    c = backend.servo_map.channel(12)
    assert bus.servo(12).read("Max Position Limit") == c.tick_range[1] != 3000
    assert f"servo 12 (joint2): Max Position Limit 3000 -> {c.tick_range[1]}" in backend.eeprom_changes


def test_eeprom_limits_that_disagree_are_refused_when_not_allowed_or_torque_is_on(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, connect=False, write_eeprom=False)
    bus.servo(12).write("Max Position Limit", 3000)
    for s in bus.servos:
        s.write("Return Delay Time", 0)  # only the limit disagrees
    with pytest.raises(BackendError, match=r"not allowed.*servo 12 \(joint2\): Max Position Limit 3000"):
        backend.connect()
    assert bus.writes_to("Max Position Limit") == [] and bus.writes_to("Torque Enable") == []

    bus, backend = rig(arm, connect=False)
    bus.servo(12).write("Min Position Limit", 1500)
    bus.servo(12).write("Torque Enable", 1)  # holding the arm: turning it off would drop it
    with pytest.raises(BackendError, match=r"torque off.*drop the arm.*servo 12.*Min Position Limit 1500") as info:
        backend.connect()
    assert info.value.hint is Hint.TORQUE_OFF
    assert bus.servo(12).read("Torque Enable") == 1 and bus.servo(12).read("Min Position Limit") == 1500
    assert bus.writes_to("Torque Enable") == [] and bus.writes_to("Goal Position") == []


def test_servo_protections_are_set_at_connect_and_then_latch(rig):
    """Shutdown cleared (as another tool may leave it) and a temperature limit above the factory one: connect puts
    them back (keeping extra Shutdown bits), lists it, and an overload then latches as it should."""
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, connect=False)
    bus.servo(12).write("Shutdown", 0x01)  # input voltage only
    bus.servo(13).write("Temperature Limit", 99)
    backend.connect()
    assert bus.servo(12).read("Shutdown") == 0x35 and bus.servo(13).read("Temperature Limit") == 80
    assert "servo 12 (joint2): Shutdown 1 -> 53" in backend.eeprom_changes
    assert "servo 13 (joint3): Temperature Limit 99 -> 80" in backend.eeprom_changes
    bus.raise_hardware_error(12, HardwareError.OVERLOAD)  # respects Shutdown, as a servo does
    with pytest.raises(BackendError, match="overload"):
        backend.read_positions()


def test_servo_protections_off_are_refused_when_not_allowed_or_torque_is_on(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)  # the rest of the EEPROM set up as the config says
    backend.close()
    for s in bus.servos:
        s.write("Torque Enable", 0)
    bus.servo(11).write("Shutdown", 0)
    strict = DynamixelBackend(arm, port=bus.port, calibration_file=False, write_eeprom=False)
    t = time.monotonic()
    with pytest.raises(BackendError, match=r"protections.*not allowed.*servo 11 \(joint1\): Shutdown 0 -> 52"):
        strict.connect()
    assert bus.writes_to("Shutdown", since=t) == [] and bus.writes_to("Torque Enable", since=t) == []

    bus.servo(11).write("Shutdown", 0x34)
    bus.servo(14).write("Max Voltage Limit", 160)  # the factory value, then...
    backend.connect()
    backend.close()  # holding: torque on
    bus.servo(14).write("Torque Enable", 0)
    bus.servo(14).write("Max Voltage Limit", 150)  # lower than the factory limit is the user's choice
    bus.servo(13).write("Temperature Limit", 90)  # hotter is not
    bus.servo(14).write("Torque Enable", 1)
    with pytest.raises(BackendError, match=r"torque off.*servo 13.*Temperature Limit 90 -> 80") as info:
        backend.connect()
    assert info.value.hint is Hint.TORQUE_OFF and bus.servo(13).read("Temperature Limit") == 90


def test_operating_mode_position_unless_the_config_asks_for_extended(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, connect=False)
    bus.servo(11).write("Operating Mode", 4)  # left in Extended Position by someone else
    backend.connect()
    assert bus.servo(11).read("Operating Mode") == 3
    extended = replace_servo(arm, 0, operating_mode=OperatingMode.EXTENDED_POSITION)
    bus, backend = rig(extended)  # from_arm presets mode 4 for it
    assert bus.servo(11).read("Operating Mode") == 4 and bus.servo(12).read("Operating Mode") == 3
    assert bus.servo(11).read("Max Position Limit") == 4095  # not used in that mode: left alone


def test_a_second_armctl_on_the_same_bus_gets_a_clear_error(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    other = DynamixelBackend(arm, port=bus.port, calibration_file=False)
    with pytest.raises(BackendError, match="in use by another program"):
        other.connect()
    backend.read_positions()  # the first one is undisturbed
    backend.close()
    other.connect()  # released on close
    other.close()


def test_missing_port_and_joint_limits_beyond_the_range():
    arm = load("open_manipulator_x")
    with pytest.raises(BackendError, match="no such port") as info:
        DynamixelBackend(arm, port="/dev/does-not-exist", calibration_file=False).connect()
    assert info.value.hint is Hint.CHECK_ADAPTER
    with pytest.raises(BackendError, match="no serial port") as info:
        DynamixelBackend(dataclasses.replace(arm, bus=armctl.Bus()), calibration_file=False).connect()
    assert info.value.hint is Hint.NAME_PORT
    with pytest.raises(BackendError, match="beyond Position mode"):
        DynamixelBackend(replace_servo(arm, 0, zero_tick=2300), calibration_file=False)
    with pytest.raises(BackendError, match="has no"):
        DynamixelBackend(load("planar_2link"))


# ----------------------------------------------------------------------------------------------- faults


def test_an_isolated_timeout_or_corrupt_reply_is_absorbed(rig):
    bus, backend = rig(load("open_manipulator_x"))
    before = backend.link.retried
    bus.drop_replies(1, servo_id=13)
    q = backend.read_positions()
    bus.corrupt_replies(1, servo_id=11)
    np.testing.assert_allclose(backend.read_positions(), q, atol=1e-9)
    assert backend.link.retried >= before + 2 and backend.fault is None


@pytest.mark.parametrize("fault", ["timeout", "corrupt", "vanished"])
def test_persistent_communication_faults_latch(rig, fault):
    bus, backend = rig(load("open_manipulator_x"))
    inject = {
        "timeout": lambda: bus.drop_replies(50, servo_id=13),
        "corrupt": lambda: bus.corrupt_replies(50, servo_id=13),
        "vanished": lambda: bus.remove_servo(13),
    }[fault]
    inject()
    with pytest.raises(CommunicationError) as info:
        backend.read_positions()
    t_fault = time.monotonic()
    err = info.value
    assert err.servo_id == 13 and err.joint == "joint3" and "3 attempts" in str(err)
    assert str(err).startswith("servo 13 (joint3): Sync Read of Present Position failed")
    assert ("corrupt" if fault == "corrupt" else "timeout") in str(err)
    assert backend.fault is err
    assert_halted(backend, bus, t_fault)


def test_overload_is_decoded_named_and_latched_until_reboot(rig):
    arm = load("wx250s")
    bus, backend = rig(arm)
    bus.raise_hardware_error(3, HardwareError.OVERLOAD)  # the shoulder's mirrored servo
    with pytest.raises(BackendError) as info:
        backend.read_positions()
    t_fault = time.monotonic()
    err = info.value
    assert err.servo_id == 3 and err.joint == "shoulder"
    assert "servo 3 (shoulder, secondary)" in str(err) and "overload error" in str(err)
    assert err.hint is Hint.REBOOT  # the CLI names the command that clears it
    assert_halted(backend, bus, t_fault)
    with pytest.raises(
        BackendError, match=r"hardware error latched: servo 3 \(shoulder, secondary\).*overload"
    ) as info:
        backend.connect()  # the servo still reports it
    assert info.value.hint is Hint.REBOOT and info.value.servo_id == 3
    assert bus.writes_to("Goal Position", since=t_fault) == []
    with Link(bus.port) as link:
        link.reboot(3)
    assert bus.servo(3).hardware_error == 0
    backend.connect()
    assert backend.fault is None and bus.servo(3).read("Torque Enable") == 1


def test_a_closed_port_is_a_fault_not_a_crash(rig):
    bus, backend = rig(load("open_manipulator_x"))
    bus.close_port()
    with pytest.raises(PortLost, match="lost the connection"):
        backend.read_positions()
    with pytest.raises(BackendError, match="halted"):
        backend.read_positions()
    backend.close()
    backend.close()


def test_a_servo_holding_in_another_mode_is_refused(rig):
    bus, backend = rig(load("open_manipulator_x"), connect=False)
    bus.servo(14).write("Operating Mode", 1, check=False)  # velocity mode...
    bus.servo(14).write("Torque Enable", 1)  # ...holding: the mode cannot be changed
    with pytest.raises(BackendError, match=r"servo 14 \(joint4\).*Operating Mode 1 -> 3"):
        backend.connect()


# -------------------------------------------------------------------------------------- watchdog, close


def test_wait_feeds_the_watchdog_and_a_silence_at_rest_is_rearmed(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    time.sleep(0.3)  # connected, not commanding yet (planning, say): not armed, so nothing fires
    assert all(s.read("Bus Watchdog") == 0 for s in bus.servos)
    drive(backend, arm.home, 0.2)  # the first command arms it; holding still
    backend.wait(0.4)
    assert all(s.read("Bus Watchdog") == 5 for s in bus.servos)
    assert not backend.gate.moving
    time.sleep(0.3)  # armctl silent: every servo stops itself
    assert all(s.read("Bus Watchdog") == -1 for s in bus.servos)
    drive(backend, arm.home + 0.1, 0.3)  # the arm was commanded to hold still: armed again, and it moves
    # (at least: a stall of this test's own host past the 100 ms watchdog adds a stop at rest, re-armed alike)
    assert backend.watchdog_rearms >= 1 and all(s.read("Bus Watchdog") == 5 for s in bus.servos)
    assert backend.protective_stops >= 1 and "re-armed, continuing from where the arm is" in backend.last_notice
    assert bus.servo(11).read("Goal Position") > 2048


def test_a_watchdog_stop_while_moving_is_a_fault(rig):
    # without its table: home + 0.8 rad on every joint puts the tool into it (the gate would hold it back)
    arm = dataclasses.replace(load("open_manipulator_x"), workspace=Workspace())
    bus, backend = rig(arm)
    gate = backend.safety_gate(1.0)  # one long step: the servos need a while to get there
    backend.command_positions(gate(arm.home + 0.8))
    time.sleep(0.25)
    assert bus.servo(11).read("Bus Watchdog") == -1
    with pytest.raises(BackendError, match=r"stopped by the Bus Watchdog while moving"):
        backend.command_positions(gate(arm.home + 0.8))
    assert_halted(backend, bus, time.monotonic())


def test_close_holds_by_default_or_turns_torque_off(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    drive(backend, arm.home + 0.05, 0.2)
    backend.read_positions()
    t = time.monotonic()
    backend.close()
    assert not backend.connected
    time.sleep(0.25)  # no watchdog stop: it holds on its own, where it was
    holds = bus.writes_to("Goal Position", since=t)  # one Sync Write, for every servo
    assert {w.instruction for w in holds} == {Instruction.SYNC_WRITE} and len({w.time for w in holds}) == 1
    assert sorted(w.servo_id for w in holds) == list(backend.servo_map.ids)
    for s in bus.servos:
        assert s.read("Torque Enable") == 1 and s.read("Bus Watchdog") == 0
        assert abs(s.read("Goal Position") - s.read("Present Position")) <= 1
    backend.close()
    with pytest.raises(BackendError, match="not connected"):
        backend.read_positions()
    bus, backend = rig(arm, on_close=CloseAction.TORQUE_OFF)
    backend.close()
    assert all(s.read("Torque Enable") == 0 for s in bus.servos)


def test_ctrl_c_mid_transaction_still_ends_in_a_clean_close(rig, monkeypatch):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, connect=False)
    with pytest.raises(KeyboardInterrupt), backend:
        ph = backend.link.ph
        real = ph.rxPacket
        calls = []

        def interrupted(port, fast):
            if not calls:
                calls.append(1)
                raise KeyboardInterrupt  # Ctrl-C inside the SDK's receive loop
            return real(port, fast)

        monkeypatch.setattr(ph, "rxPacket", interrupted)
        t_interrupt = time.monotonic()
        backend.read_positions()
    assert not backend.connected and backend.fault is None
    assert bus.writes_to("Bus Watchdog", since=t_interrupt)  # close() still reached the servos
    assert all(s.read("Torque Enable") == 1 for s in bus.servos)
    with Link(bus.port):  # and released the port
        pass


def test_torque_off_and_on_without_a_jump(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    backend.set_torque(False)
    assert not backend.torque and all(s.read("Torque Enable") == 0 for s in bus.servos)
    gate = backend.safety_gate(CONTROL_DT)
    for _ in range(10):
        backend.command_positions(gate(arm.home + 0.5))  # stored, not acted on
    bus.set_present_position_tick(12, 2300)  # moved by hand while limp
    backend.read_positions()
    t = time.monotonic()
    backend.set_torque(True)
    assert [int.from_bytes(w.data, "little") for w in bus.writes_to("Goal Position", 12, since=t)] == [2300]
    time.sleep(0.05)
    assert bus.servo(12).read("Present Position") == 2300
    assert backend.read_positions()[1] == pytest.approx((2300 - 2048) / TICKS_PER_RAD)


# ------------------------------------------------------------------------------------------- clock, misc


class FakeClock:
    def __init__(self):
        self.t = 1000.0
        self.slept = []

    def monotonic(self):
        return self.t

    def sleep(self, seconds):
        self.slept.append(seconds)
        self.t += seconds


def test_wait_is_deadline_based(rig, monkeypatch):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm, watchdog=None)
    clock = FakeClock()
    monkeypatch.setattr(dxl, "time", clock)
    start = clock.t
    for _ in range(20):
        clock.t += 0.005  # the loop's own work is absorbed by the deadline
        backend.wait(0.01)
    assert clock.t - start == pytest.approx(0.005 + 20 * 0.01)  # not 20 × 0.015
    before = clock.t
    clock.t += 0.015  # a late tick: no sleep, no catch-up burst
    backend.wait(0.01)
    assert clock.t == before + 0.015 and backend.overruns == 1
    clock.t += 0.05  # back after a pause: a full period
    backend.wait(0.01)
    assert clock.slept[-1] == pytest.approx(0.01)
    with pytest.raises(ValueError):
        backend.wait(-1.0)


def test_wait_sleeps_in_real_time(rig):
    bus, backend = rig(load("open_manipulator_x"))
    t0, w0 = backend.now(), time.monotonic()
    backend.wait(0.05)
    assert backend.now() - t0 >= 0.05 and time.monotonic() - w0 >= 0.05


def test_joints_and_gripper_of_one_tick_come_from_one_sync_read(rig):
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    backend.wait(0.01)
    n = len(bus.log)
    backend.read_positions()
    assert backend.read_gripper() == pytest.approx(0.0)  # the bus powered up at the zero ticks
    assert len(bus.log) == n + 1  # one Sync Read for both (answered, so logged)
    backend.wait(0.01)
    m = len(bus.log)
    backend.read_gripper()  # a new tick: read again
    assert len(bus.log) == m + 1 and bus.log[-1].instruction == Instruction.SYNC_READ


def test_full_feedback_reads_velocity_in_the_same_sync_read(rig):
    # without its table: home + 0.8 rad on every joint puts the tool into it (the gate would hold it back)
    arm = dataclasses.replace(load("open_manipulator_x"), workspace=Workspace())
    # no Bus Watchdog: a loaded machine's stall would stop the servos (tested on its own below), not the point here
    bus, backend = rig(arm, feedback=Feedback.FULL, watchdog=None)
    t = time.monotonic()
    backend.read_positions()
    assert backend.read_velocities().shape == (arm.n,) and np.all(backend.read_velocities() == 0.0)  # at rest
    gate = backend.safety_gate(1.0)  # one long step: the servos accelerate along their profiles
    seen, deadline = None, time.monotonic() + 60.0
    for k in range(20):  # a stalled host may see a whole move end unread: then send the arm back, and look again
        command = gate(arm.home + (0.8 if k % 2 == 0 else 0.0))
        direction = np.sign(command.q - backend.read_positions())
        backend.command_positions(command)
        while np.max(np.abs(backend.read_positions() - command.q)) > 0.02 and time.monotonic() < deadline:
            if np.all(backend.read_velocities() * direction > 0.5):  # all moving, toward the goal, in rad/s
                seen = backend.read_velocities()
                break
        if seen is not None or time.monotonic() > deadline:
            break
    assert seen is not None, "no read caught the servos moving toward their goal"
    reads = [p for p in silent_since(bus, t) if p.instruction == Instruction.SYNC_READ]
    assert reads and all(p.params[2:4] == (10).to_bytes(2, "little") for p in reads)
    bus2, plain = rig(arm)
    with pytest.raises(BackendError, match="Feedback.FULL"):
        plain.read_velocities()


def test_latency_timer_warning(tmp_path, rig, monkeypatch):
    (tmp_path / "ttyUSB7").mkdir()
    (tmp_path / "ttyUSB7" / "latency_timer").write_text("16\n")
    assert usb_latency_timer("/dev/ttyUSB7", tmp_path) == 16
    assert usb_latency_timer("/dev/pts/3", tmp_path) is None
    monkeypatch.setattr(dxl, "usb_latency_timer", lambda port: 16)
    with pytest.warns(LatencyTimerWarning, match="16 ms"):
        rig(load("open_manipulator_x"))
    monkeypatch.setattr(dxl, "usb_latency_timer", lambda port: 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LatencyTimerWarning)
        rig(load("open_manipulator_x"))


# ------------------------------------------------------------------------------------------- calibration


def _calibrated(arm, zero_ticks, firmware=48):
    smap = ServoMap.from_arm(arm)
    identities = {c.servo_id: (c.model.model_number, firmware) for c in smap.channels}
    return Calibration.record(arm, smap, zero_ticks, identities, port="/dev/ttyTEST")


def test_calibration_overrides_zero_ticks_and_is_checked_at_connect(rig, tmp_path):
    arm = load("open_manipulator_x")
    calibration = _calibrated(arm, {12: 2100, 13: 2000})
    bus, backend = rig(arm, calibration=calibration)
    assert backend.servo_map.channel(12).zero_tick == 2100 and backend.servo_map.channel(11).zero_tick == 2048
    q = backend.read_positions()  # the bus powered up at the config's zero ticks
    assert q[1] == pytest.approx((2048 - 2100) / TICKS_PER_RAD) and q[2] == pytest.approx(48 / TICKS_PER_RAD)
    assert bus.servo(12).read("Min Position Limit") == backend.servo_map.channel(12).tick_range[0]
    stale = _calibrated(arm, {12: 2100}, firmware=41)
    bus, backend = rig(arm, calibration=stale, connect=False)
    with pytest.raises(
        BackendError, match=r"calibration does not match.*servo 12 \(joint2\): firmware 48 on the bus, 41"
    ) as info:
        backend.connect()
    assert info.value.hint is Hint.RECALIBRATE


def test_a_stall_just_before_a_goal_goes_out_is_seen_after_it(rig, monkeypatch):
    """The process held up between its silence check and the Sync Write (a busy machine): the servos' watchdogs
    fired and refused that goal. The backend must find out from the send time, not from the check before it."""
    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    drive(backend, arm.home, 0.2)  # at rest, watchdogs fed
    send = backend.link.sync_write
    stalls = iter([0.25])

    def late_send(writer):
        delay = next(stalls, 0.0)
        time.sleep(delay)
        send(writer)

    monkeypatch.setattr(backend.link, "sync_write", late_send)
    drive(backend, arm.home + 0.1, 0.5)  # the first of these goals is refused; the backend re-arms and resends
    assert backend.watchdog_rearms >= 1 and all(s.read("Bus Watchdog") == 5 for s in bus.servos)
    assert np.abs(backend.read_positions() - (arm.home + 0.1)).max() < math.radians(1.0)


# ------------------------------------------------------------------------------- protective stops, busy host


WATCHDOG = 0.3  # s


def _slow_move_with_stalls(rig, stalls: int, during=None):
    """A slow OM-X joint move whose loop is held up ``stalls`` times mid-motion (a busy host, injected through the
    progress callback) for 0.8 s, against a 0.3 s watchdog (so that this test's own host stalls rarely add a
    stop); ``during(bus)`` runs inside each stall, after the servos stopped themselves. Returns ``(bus, backend, controller, plan, notices, seen)``: ``seen`` holds, per stall,
    every servo's Bus Watchdog register and the joints' motion (rad) over the stall's last 0.2 s."""
    from armctl.motion.controller import Controller
    from armctl.motion.planning import joint_move

    arm = load("open_manipulator_x")
    bus, backend = rig(arm, watchdog=WATCHDOG)
    notices: list[str] = []
    controller = Controller(backend, on_notice=notices.append)
    goal = np.clip(arm.home + np.radians([30, 0, 0, 0]), arm.lower, arm.upper)
    plan = joint_move(arm, controller.q, goal, dt=controller.dt, speed=0.2)  # slow: always near its last goal
    seen: list[tuple[list[int], float]] = []
    at = [0.2 + 0.15 * k for k in range(stalls)]

    def stall(fraction: float) -> None:
        if at and fraction > at[0]:
            at.pop(0)
            time.sleep(2 * WATCHDOG)  # two watchdog periods without a word: the servos stop themselves ...
            before = np.array([s.read("Present Position") for s in bus.servos], dtype=float)
            time.sleep(0.2)  # ... and stay stopped
            after = np.array([s.read("Present Position") for s in bus.servos], dtype=float)
            seen.append(([s.read("Bus Watchdog") for s in bus.servos], float(np.abs(after - before).max())))
            if during is not None:
                during(bus)

    return bus, backend, controller, plan, notices, seen, stall


def test_a_stall_while_moving_stops_the_arm(rig):
    """The safety behaviour on its own: the loop held up mid-motion, every servo stops itself by its Bus Watchdog
    and stays stopped while armctl is silent ("moving" is judged from the commanded velocity, not the distance
    to the goal: a servo tracking a slow stream is always close to it)."""
    bus, backend, controller, plan, notices, seen, stall = _slow_move_with_stalls(rig, 1)
    controller.follow(plan, progress=stall)
    ((registers, motion),) = seen
    assert registers == [-1] * len(bus.servos)  # every watchdog fired
    assert motion <= 1  # encoder ticks: at rest while armctl said nothing


def test_after_a_watchdog_stop_mid_motion_the_arm_resumes_from_where_it_rests_and_says_so(rig):
    """Issue 11: a busy host's half second must not fail the job. Once the arm is at rest and healthy the
    watchdogs are cleared, the stream approaches its last sample from where the arm stopped and goes on; the
    notice says so, and the motion ends at its goal."""
    from armctl.motion.controller import MAX_RESUMES

    bus, backend, controller, plan, notices, seen, stall = _slow_move_with_stalls(rig, 2)
    report = controller.follow(plan, progress=stall)
    # (a stall of this test's own host past the watchdog adds a stop, resumed alike)
    assert len(seen) == 2 and 2 <= report.resumed_moving_stops == backend.stops_recovered <= MAX_RESUMES, notices
    resumed = [n for n in notices if "stopped the arm mid-motion" in n]
    assert len(resumed) == report.resumed_moving_stops and all(
        "came to rest healthy: resuming the remaining" in n for n in resumed
    )
    assert all(s.read("Bus Watchdog") == 15 for s in bus.servos)  # armed again (20 ms units)
    assert np.abs(controller.q - plan.q[-1]).max() < math.radians(0.5)


def test_a_watchdog_stop_is_not_resumed_when_a_servo_is_in_error(rig):
    def overload(bus) -> None:
        if not bus.servo(12).hardware_error:
            bus.raise_hardware_error(12, HardwareError.OVERLOAD)

    bus, backend, controller, plan, notices, seen, stall = _slow_move_with_stalls(rig, 1, during=overload)
    with pytest.raises(
        BackendError, match="stopped by the Bus Watchdog while moving.*not resumed: a servo is not healthy"
    ) as info:
        controller.follow(plan, progress=stall)
    assert info.value.exit_code == 1 and not [n for n in notices if "resuming" in n]
    assert "Overload" in str(backend.fault) or "overload" in str(backend.fault).lower()
    assert_halted(backend, bus, time.monotonic())


def test_a_stream_stopped_by_its_watchdog_more_than_max_resumes_times_is_a_fault(rig):
    from armctl.motion.controller import MAX_RESUMES

    bus, backend, controller, plan, notices, seen, stall = _slow_move_with_stalls(rig, MAX_RESUMES + 1)
    with pytest.raises(BackendError, match="not resumed: it stopped too often"):
        controller.follow(plan, progress=stall)
    # (a stall of this test's own host past the watchdog may count as one of them)
    assert 1 <= len(seen) <= MAX_RESUMES + 1 and backend.stops_recovered == MAX_RESUMES
    assert all(s.read("Bus Watchdog") == -1 for s in bus.servos)  # stopped, and left stopped
    assert_halted(backend, bus, time.monotonic())


def test_a_stall_while_holding_still_resumes_from_where_the_arm_is_and_says_so(rig):
    from armctl.motion.controller import Controller

    arm = load("open_manipulator_x")
    bus, backend = rig(arm)
    notices: list[str] = []
    controller = Controller(backend, on_notice=notices.append)
    for _ in range(20):
        controller.tick(controller.q)  # holding still: armed and fed
    time.sleep(0.3)  # the host held the loop up; the servos stopped themselves, at rest
    goal = np.clip(arm.home + np.radians([10, 0, 0, 0]), arm.lower, arm.upper)
    report = controller.move_joints(goal)
    # (at least one: a stall of this test's own host past the 100 ms watchdog adds a stop, resumed alike)
    assert report.resumed_stops >= 1 and backend.protective_stops >= report.resumed_stops
    assert any("stopped the arm at rest" in n and "continuing" in n for n in notices), notices
    assert np.abs(controller.q - goal).max() < math.radians(1.0)


def test_a_stall_while_a_read_awaits_its_reply_is_seen_by_the_next_command(rig, monkeypatch):
    """The process held up after a Sync Read's request went out (SIGSTOP while it waited for the reply, a busy
    host): the servos count silence from that request, so their watchdogs fire; the reply, read late, must not
    count as fresh contact. Seen in CI: the next goals went to servos that refused them, the jog ended 178 mm short
    instead of resuming."""
    from armctl.errors import WatchdogStop

    arm = dataclasses.replace(load("open_manipulator_x"), workspace=Workspace())
    bus, backend = rig(arm)
    gate = backend.safety_gate(CONTROL_DT)
    drive(backend, arm.home, 0.2)
    read = backend.link.sync_read
    stalls = iter([0.3])

    def late_reply(reader, **kwargs):
        replies = read(reader, **kwargs)
        time.sleep(next(stalls, 0.0))  # three watchdog periods after the request went out
        return replies

    monkeypatch.setattr(backend.link, "sync_read", late_reply)
    target = arm.home + np.radians([20.0, 0, 0, 0])
    with pytest.raises(WatchdogStop, match="stopped by the Bus Watchdog while moving"):
        for _ in range(100):
            backend.command_positions(gate(target))
            backend.wait(CONTROL_DT)
            backend.read_positions()
    assert all(s.read("Bus Watchdog") == -1 for s in bus.servos)
