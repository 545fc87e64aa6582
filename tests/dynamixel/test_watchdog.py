"""Tests of armctl.dynamixel.watchdog: the Bus Watchdog period in register units, and whether a stop
was a fault. (Firing, re-arming and the fault, on the emulated bus, are tests/dynamixel/test_backend.py's.)"""

from __future__ import annotations

import re

import pytest

from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.watchdog import check_watchdog_stop, watchdog_units
from armctl.errors import BackendError
from tests.helpers import load


def test_watchdog_units_are_20_ms_steps_within_the_register():
    assert watchdog_units(0.1) == 5 and watchdog_units(2.54) == 127 and watchdog_units(0.02) == 1
    assert watchdog_units(None) == 0 and watchdog_units(0.0) == 0
    for period in (0.005, 2.6):
        with pytest.raises(ValueError, match="0.02 ~ 2.54 s"):
            watchdog_units(period)


def test_a_watchdog_stop_is_a_fault_only_while_the_arm_was_commanded_to_move():
    smap = ServoMap.from_arm(load("open_manipulator_x"))
    c = smap.channels[1]
    check_watchdog_stop(smap, [c.servo_id], False, 0.2, 0.1)  # held still: re-armed by the caller
    check_watchdog_stop(smap, [], True, 0.2, 0.1)  # nothing fired
    with pytest.raises(
        BackendError, match=rf"{re.escape(c.label)} stopped by the Bus Watchdog while moving.*200 ms \(limit 100 ms\)"
    ) as info:
        check_watchdog_stop(smap, [c.servo_id], True, 0.2, 0.1)
    assert info.value.servo_id == c.servo_id and info.value.joint == c.name
