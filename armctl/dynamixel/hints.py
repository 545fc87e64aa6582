"""The advice the Dynamixel stack attaches to its errors (:attr:`armctl.errors.ArmctlError.hint`).

Worded without armctl's command line: the CLI renders each hint in its own terms (a command or a flag), other
callers can show the text as it is. The error's ``servo_id`` names the servo a hint is about, where there is one.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Hint"]


class Hint(StrEnum):
    """One piece of advice; the value is the neutral text."""

    #: A servo latched a hardware error (its torque is off): a Reboot instruction clears it.
    REBOOT = "reboot the servo once the cause of the fault is removed, then connect again"
    #: EEPROM settings can only be written with torque off, and turning it off drops the arm.
    TORQUE_OFF = "support the arm, turn its torque off (a reboot does) and connect again"
    #: No serial port was named, here or in the arm description's [bus] table.
    NAME_PORT = "name the serial port, or set [bus] port in the arm description"
    #: The serial port does not exist.
    CHECK_ADAPTER = "check that the USB adapter is plugged in and name its port"
    #: The servos are not those a calibration was recorded with.
    RECALIBRATE = "calibrate the arm again"
