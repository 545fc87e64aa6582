"""``armctl torque CONFIG on|off`` against emulated servos (profile physics: a servo with torque on heads for its
Goal Position, so a stale goal would show as a jump); the sim backend is refused, saying why."""

from __future__ import annotations

import time

import pytest

from armctl.dynamixel.virtual_bus import VirtualBus
from tests.helpers import assert_clean_error, config, load
from tests.helpers import run_armctl as run

NAME = "open_manipulator_x"


@pytest.fixture
def bus():
    with VirtualBus.from_arm(load(NAME)) as virtual:
        yield virtual


def torque(bus: VirtualBus, state: str):
    return run("torque", config(NAME), state, "--port", bus.port)


def test_torque_off_leaves_every_servo_limp(bus: VirtualBus) -> None:
    assert torque(bus, "on").returncode == 0
    assert all(s.read("Torque Enable") == 1 for s in bus.servos)
    result = torque(bus, "off")
    assert result.returncode == 0, result.stderr
    assert "torque off" in result.stdout
    assert all(s.read("Torque Enable") == 0 for s in bus.servos), "joints and gripper"


def test_torque_on_holds_where_the_arm_is_never_heading_for_a_stale_goal(bus: VirtualBus) -> None:
    for k, servo in enumerate(bus.servos):  # moved by hand with torque off, and an old goal far from there
        bus.set_present_position_tick(servo.spec.id, 1500 + 100 * k)
        servo.write("Goal Position", 2600)
    result = torque(bus, "on")
    assert result.returncode == 0, result.stderr
    time.sleep(0.3)  # a servo heading for 2600 at its profile speed would have moved hundreds of ticks by now
    for k, servo in enumerate(bus.servos):
        assert servo.read("Torque Enable") == 1
        assert servo.read("Goal Position") == 1500 + 100 * k
        assert abs(servo.read("Present Position") - (1500 + 100 * k)) <= 1


def test_the_sim_backend_is_refused_with_the_way_to_a_persistent_arm() -> None:
    assert_clean_error(run("torque", config(NAME), "on", "--backend", "sim"), 2, "sim-bus", "fresh twin")


def test_a_bad_state_is_a_usage_error() -> None:
    assert_clean_error(run("torque", config(NAME), "maybe"), 2, "invalid choice")
