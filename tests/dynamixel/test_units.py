"""Tests of armctl.dynamixel.units: SI limits and gains in X-series register units."""

from __future__ import annotations

import math

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.units import FEEDFORWARD_MAX, feedforward_units, profile_units


def test_profile_units_never_mean_unlimited():
    assert profile_units(math.pi, 4 * math.pi) == (131, 34)  # 30 rpm / 0.229 rpm; 7200 rpm² / 214.577 rpm²
    assert profile_units(1e-6, 1e-6) == (1, 1)
    assert profile_units(1e6, 1e9) == (32_767, 32_767)
    assert ctd.BUS_WATCHDOG_UNIT_MS == 20


def test_feedforward_units_in_pwm_per_register_unit():
    # XM430-W350, 4.1 N·m = PWM 885: 1 N·m per rad/s × 0.229 rpm (0.023981 rad/s) = 0.023981 N·m = PWM 5.1763,
    # × 4 (KFF = register / 4) = 20.7; 0.01 kg·m² × 214.577 rpm² (0.37451 rad/s²) = PWM 0.80840, × 4 = 3.23
    assert feedforward_units(1.0, 0.01, 4.1) == (21, 3)
    assert feedforward_units(0.0, -1.0, 4.1) == (0, 0)  # clamped at 0
    assert feedforward_units(1e3, 1e3, 4.1) == (FEEDFORWARD_MAX, FEEDFORWARD_MAX)
