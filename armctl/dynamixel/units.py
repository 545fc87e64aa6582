"""SI limits and gains in X-series register units: Profile Velocity/Acceleration and Feedforward 1st/2nd Gain.

Feed-forward gains (ROBOTIS e-Manual, X-series, "Position PID Gain, Feedforward 1st/2nd Gains (88, 90)"): the
position controller adds KFF1st · (desired velocity) + KFF2nd · (desired acceleration) to its PWM output, the desired
values coming from its own trajectory (Velocity Trajectory), with KFF = register / 4. The e-Manual gives no units for
the desired velocity/acceleration (ROBOTIS: tune by experiment); armctl takes them in the control table's own units,
Velocity Trajectory / Profile Velocity (0.229 rev/min) and Profile Acceleration (214.577 rev/min²), with PWM 885 =
the stall torque. (The twin behind the virtual bus, :mod:`armctl.twin.bus_physics`, only asks whether the gains are
non-zero: it then drives the joint with its own feed-forward model.)
"""

from __future__ import annotations

import math

from armctl.dynamixel import control_table_data as ctd

__all__ = ["profile_units", "feedforward_units", "FEEDFORWARD_DIVISOR", "PWM_FULL_SCALE", "FEEDFORWARD_MAX"]

FEEDFORWARD_DIVISOR, PWM_FULL_SCALE, FEEDFORWARD_MAX = 4.0, 885.0, 16_383
PROFILE_MAX = 32_767  # Profile Velocity / Profile Acceleration register maximum
_VEL_UNIT = ctd.VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0  # rad/s per Velocity Trajectory unit
_ACC_UNIT = ctd.ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0  # rad/s² per Profile Acceleration unit


def profile_units(max_velocity: float, max_acceleration: float) -> tuple[int, int]:
    """``(Profile Velocity, Profile Acceleration)`` register values for limits in rad/s and rad/s² (never 0,
    which would mean unlimited)."""
    rpm = max_velocity * 60.0 / (2.0 * math.pi)
    rpm2 = max_acceleration * 3600.0 / (2.0 * math.pi)
    return (
        min(PROFILE_MAX, max(1, round(rpm / ctd.VELOCITY_UNIT_RPM))),
        min(PROFILE_MAX, max(1, round(rpm2 / ctd.ACCELERATION_UNIT_RPM2))),
    )


def feedforward_units(velocity_gain: float, acceleration_gain: float, stall_torque: float) -> tuple[int, int]:
    """``(Feedforward 1st Gain, Feedforward 2nd Gain)`` register values for a servo of ``stall_torque`` N·m that
    should add ``velocity_gain`` N·m per rad/s and ``acceleration_gain`` N·m per rad/s² (kg·m²) of desired motion,
    rounded and clamped to 0 ~ 16,383."""
    per_pwm = stall_torque / PWM_FULL_SCALE

    def reg(gain: float, unit: float) -> int:
        return min(FEEDFORWARD_MAX, max(0, round(FEEDFORWARD_DIVISOR * gain * unit / per_pwm)))

    return reg(velocity_gain, _VEL_UNIT), reg(acceleration_gain, _ACC_UNIT)
