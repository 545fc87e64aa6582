"""Tests of armctl.dynamixel.watchdog: the Bus Watchdog period in register units, and at rest or not after it
fired. (Firing, re-arming and the fault, on the emulated bus, are tests/dynamixel/test_backend.py's.)"""

from __future__ import annotations

import re

import pytest

from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.watchdog import check_stopped_at_rest, watchdog_units
from armctl.errors import BackendError
from tests.helpers import load


def test_watchdog_units_are_20_ms_steps_within_the_register():
    assert watchdog_units(0.1) == 5 and watchdog_units(2.54) == 127 and watchdog_units(0.02) == 1
    assert watchdog_units(None) == 0 and watchdog_units(0.0) == 0
    for period in (0.005, 2.6):
        with pytest.raises(ValueError, match="0.02 ~ 2.54 s"):
            watchdog_units(period)


def test_a_servo_stopped_near_its_goal_was_at_rest_one_short_of_it_was_moving():
    smap = ServoMap.from_arm(load("open_manipulator_x"))
    c = smap.channels[1]
    goal = {c.servo_id: 2048}
    check_stopped_at_rest(smap, [c.servo_id], {c.servo_id: 2048 + 22}, goal, 0.2, 0.1)  # 22 ticks: 1.9 degrees
    with pytest.raises(BackendError, match=rf"{re.escape(c.label)} stopped short.*200 ms \(limit 100 ms\)") as info:
        check_stopped_at_rest(smap, [c.servo_id], {c.servo_id: 2048 + 24}, goal, 0.2, 0.1)  # 2.1 degrees
    assert info.value.servo_id == c.servo_id and info.value.joint == c.name
    check_stopped_at_rest(smap, [c.servo_id], {c.servo_id: 3000}, {}, 0.2, 0.1)  # no goal taken yet: at rest
