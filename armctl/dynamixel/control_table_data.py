"""X-series control-table facts that the SDK model files do not carry: area, access, default value, range.

Data only. Addresses and sizes are deliberately absent: :func:`armctl.dynamixel.control_table.control_table` reads
them from the model files shipped with ``dynamixel-sdk`` and joins them with this data; item names here are the names
used in those files (``"Protocol Type"``, ``"Secondary(Shadow) ID"``, ``"Present Load"`` ...). The Operating Mode
values are named by :class:`armctl.dynamixel.control_table.ControlMode`.

Source: ROBOTIS e-Manual, control-table pages of each model (emanual.robotis.com/docs/en/dxl/x/<model>/,
"Control Table of EEPROM Area" / "Control Table of RAM Area"). Notes on the transcription:

* ``default`` is the e-Manual's "Initial/Default Value"; ``None`` where the e-Manual gives "-" (the firmware
  fills the item at power-up, e.g. Present Position, or Goal Position which starts at Present Position).
* ``range`` is ``(low, high)``; a bound given as a string names another item whose current value is the bound,
  ``"-X"`` meaning minus that value (the e-Manual's "-PWM Limit(36) ~ PWM Limit(36)"). Bounds that are other
  items are *limits*: exceeding them is a Data Limit Error (0x06); exceeding a numeric range is a Data Range
  Error (0x04). ``values`` lists the only accepted values where the e-Manual enumerates them.
* Goal Position's ``range`` holds in Position Control Mode only; in Extended Position and Current-based
  Position Control Mode the e-Manual range is :data:`EXTENDED_POSITION_RANGE`.
* Bus Watchdog: the table lists "1 ~ 127"; 0 disables/clears it and -1 (0xFF) is the error state the servo
  itself writes, so the writable range is 0 ~ 127.
* Secondary(Shadow) ID: the table lists "0 ~ 252", but 253 ~ 255 are accepted and disable it (default 255).
* Voltage limits of XM430-W350: one revision of the page prints "110 ~ 300" next to a default of 95; the
  XM430-W210/XH430/XM540 pages (same electronics) give 95 ~ 160, which is used here.
* Models without their own entry share the XM430-W350 data where their e-Manual page agrees; the differences
  are listed per model below (Velocity Limit, Current Limit, gains, voltage and temperature limits).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "ItemInfo",
    "DATA",
    "INDIRECT_BLOCKS",
    "EEPROM_END",
    "EXTENDED_POSITION_RANGE",
    "BAUD_RATES",
    "DRIVE_MODE_REVERSE",
    "DRIVE_MODE_TIME_BASED",
    "DRIVE_MODE_TORQUE_ON_BY_GOAL",
    "MOVING_STATUS_IN_POSITION",
    "MOVING_STATUS_PROFILE_ONGOING",
    "MOVING_STATUS_FOLLOWING_ERROR",
    "MOVING_STATUS_PROFILE_TYPE",
    "VELOCITY_UNIT_RPM",
    "ACCELERATION_UNIT_RPM2",
    "RETURN_DELAY_UNIT_US",
    "BUS_WATCHDOG_UNIT_MS",
    "BUS_WATCHDOG_ERROR",
    "CLEAR_MULTI_TURN_PARAMS",
]


@dataclass(frozen=True)
class ItemInfo:
    """What the e-Manual says about one control-table item."""

    area: str  # "EEPROM" (address < 64, writable only with Torque Enable = 0) or "RAM"
    access: str  # "R" or "RW"
    default: int | None  # None: "-" in the e-Manual (set by the firmware)
    range: tuple[int | str, int | str] | None = None
    signed: bool = False  # two's complement value
    values: tuple[int, ...] | None = None  # the only valid values, where enumerated
    unit: str | None = None


EEPROM_END = 64  # addresses below this are EEPROM
EXTENDED_POSITION_RANGE = (-1_048_575, 1_048_575)  # Goal Position in modes 4 and 5 (-256 ~ 256 rev)
BAUD_RATES = {0: 9_600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
DRIVE_MODE_REVERSE = 0x01  # bit 0: Normal/Reverse
DRIVE_MODE_TIME_BASED = 0x04  # bit 2: Velocity-based (0) / Time-based (1) profile
DRIVE_MODE_TORQUE_ON_BY_GOAL = 0x08  # bit 3: Torque On by Goal Update (firmware v45+)
MOVING_STATUS_IN_POSITION = 0x01
MOVING_STATUS_PROFILE_ONGOING = 0x02
MOVING_STATUS_FOLLOWING_ERROR = 0x08
MOVING_STATUS_PROFILE_TYPE = {"none": 0x00, "rectangular": 0x10, "triangular": 0x20, "trapezoidal": 0x30}
VELOCITY_UNIT_RPM = 0.229  # Profile Velocity, Goal/Present Velocity, Velocity Limit, Moving Threshold
ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration (velocity-based profile)
RETURN_DELAY_UNIT_US = 2
BUS_WATCHDOG_UNIT_MS = 20
BUS_WATCHDOG_ERROR = -1  # value of Bus Watchdog after it fired
CLEAR_MULTI_TURN_PARAMS = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])  # Clear (0x10) instruction, option 0x01

_E, _R = "EEPROM", "RAM"
_GAIN = (0, 16_383)

# XM430-W350 (Model Number 1020).
_XM430_W350: dict[str, ItemInfo] = {
    "Model Number": ItemInfo(_E, "R", 1020),
    "Model Information": ItemInfo(_E, "R", None),
    "Firmware Version": ItemInfo(_E, "R", None),
    "ID": ItemInfo(_E, "RW", 1, (0, 252)),
    "Baud Rate": ItemInfo(_E, "RW", 1, (0, 7)),
    "Return Delay Time": ItemInfo(_E, "RW", 250, (0, 254), unit="2 us"),
    "Drive Mode": ItemInfo(_E, "RW", 0, (0, 5)),
    "Operating Mode": ItemInfo(_E, "RW", 3, (0, 16), values=(0, 1, 3, 4, 5, 16)),
    "Secondary(Shadow) ID": ItemInfo(_E, "RW", 255, (0, 255)),
    "Protocol Type": ItemInfo(_E, "RW", 2, (1, 2)),
    "Homing Offset": ItemInfo(_E, "RW", 0, (-1_044_479, 1_044_479), signed=True, unit="1 pulse"),
    "Moving Threshold": ItemInfo(_E, "RW", 10, (0, 1023), unit="0.229 rev/min"),
    "Temperature Limit": ItemInfo(_E, "RW", 80, (0, 100), unit="1 degC"),
    "Max Voltage Limit": ItemInfo(_E, "RW", 160, (95, 160), unit="0.1 V"),
    "Min Voltage Limit": ItemInfo(_E, "RW", 95, (95, 160), unit="0.1 V"),
    "PWM Limit": ItemInfo(_E, "RW", 885, (0, 885), unit="0.113 %"),
    "Current Limit": ItemInfo(_E, "RW", 1193, (0, 1193), unit="2.69 mA"),
    "Velocity Limit": ItemInfo(_E, "RW", 200, (0, 1023), unit="0.229 rev/min"),
    "Max Position Limit": ItemInfo(_E, "RW", 4095, (0, 4095), unit="1 pulse"),
    "Min Position Limit": ItemInfo(_E, "RW", 0, (0, 4095), unit="1 pulse"),
    "Shutdown": ItemInfo(_E, "RW", 52),
    "Torque Enable": ItemInfo(_R, "RW", 0, (0, 1)),
    "LED": ItemInfo(_R, "RW", 0, (0, 1)),
    "Status Return Level": ItemInfo(_R, "RW", 2, (0, 2)),
    "Registered Instruction": ItemInfo(_R, "R", 0, (0, 1)),
    "Hardware Error Status": ItemInfo(_R, "R", 0),
    "Velocity I Gain": ItemInfo(_R, "RW", 1920, _GAIN),
    "Velocity P Gain": ItemInfo(_R, "RW", 100, _GAIN),
    "Position D Gain": ItemInfo(_R, "RW", 0, _GAIN),
    "Position I Gain": ItemInfo(_R, "RW", 0, _GAIN),
    "Position P Gain": ItemInfo(_R, "RW", 800, _GAIN),
    "Feedforward 2nd Gain": ItemInfo(_R, "RW", 0, _GAIN),
    "Feedforward 1st Gain": ItemInfo(_R, "RW", 0, _GAIN),
    "Bus Watchdog": ItemInfo(_R, "RW", 0, (0, 127), signed=True, unit="20 ms"),
    "Goal PWM": ItemInfo(_R, "RW", None, ("-PWM Limit", "PWM Limit"), signed=True, unit="0.113 %"),
    "Goal Current": ItemInfo(_R, "RW", None, ("-Current Limit", "Current Limit"), signed=True, unit="2.69 mA"),
    "Goal Velocity": ItemInfo(_R, "RW", None, ("-Velocity Limit", "Velocity Limit"), signed=True, unit="0.229 rev/min"),
    "Profile Acceleration": ItemInfo(_R, "RW", 0, (0, 32_767), unit="214.577 rev/min^2 or 1 ms"),
    "Profile Velocity": ItemInfo(_R, "RW", 0, (0, 32_767), unit="0.229 rev/min or 1 ms"),
    "Goal Position": ItemInfo(
        _R, "RW", None, ("Min Position Limit", "Max Position Limit"), signed=True, unit="1 pulse"
    ),
    "Realtime Tick": ItemInfo(_R, "R", None, (0, 32_767), unit="1 ms"),
    "Moving": ItemInfo(_R, "R", 0, (0, 1)),
    "Moving Status": ItemInfo(_R, "R", 0),
    "Present PWM": ItemInfo(_R, "R", None, signed=True, unit="0.113 %"),
    "Present Current": ItemInfo(_R, "R", None, signed=True, unit="2.69 mA"),
    "Present Velocity": ItemInfo(_R, "R", None, signed=True, unit="0.229 rev/min"),
    "Present Position": ItemInfo(_R, "R", None, signed=True, unit="1 pulse"),
    "Velocity Trajectory": ItemInfo(_R, "R", None, signed=True, unit="0.229 rev/min"),
    "Position Trajectory": ItemInfo(_R, "R", None, signed=True, unit="1 pulse"),
    "Present Input Voltage": ItemInfo(_R, "R", None, unit="0.1 V"),
    "Present Temperature": ItemInfo(_R, "R", None, unit="1 degC"),
}

_XL430_W250: dict[str, ItemInfo] = {
    k: v for k, v in _XM430_W350.items() if k not in ("Current Limit", "Goal Current", "Present Current")
}
_XL430_W250.update(
    {
        "Model Number": ItemInfo(_E, "R", 1060),
        "Drive Mode": ItemInfo(_E, "RW", 0, (0, 13)),
        "Operating Mode": ItemInfo(_E, "RW", 3, (0, 16), values=(1, 3, 4, 16)),
        "Temperature Limit": ItemInfo(_E, "RW", 72, (0, 100), unit="1 degC"),
        "Max Voltage Limit": ItemInfo(_E, "RW", 140, (60, 140), unit="0.1 V"),
        "Min Voltage Limit": ItemInfo(_E, "RW", 60, (60, 140), unit="0.1 V"),
        "Velocity Limit": ItemInfo(_E, "RW", 265, (0, 1023), unit="0.229 rev/min"),
        "Velocity I Gain": ItemInfo(_R, "RW", 1000, _GAIN),
        "Position D Gain": ItemInfo(_R, "RW", 4000, _GAIN),
        "Position P Gain": ItemInfo(_R, "RW", 640, _GAIN),
        "Present Load": ItemInfo(_R, "R", None, (-1000, 1000), signed=True, unit="0.1 %"),
    }
)

_XM430_W210 = {
    **_XM430_W350,
    "Model Number": ItemInfo(_E, "R", 1030),
    "Velocity Limit": ItemInfo(_E, "RW", 330, (0, 1023), unit="0.229 rev/min"),
}

_XH430_W350 = {
    **_XM430_W350,
    "Model Number": ItemInfo(_E, "R", 1000),
    "Current Limit": ItemInfo(_E, "RW", 648, (0, 648), unit="2.69 mA"),
    "Velocity Limit": ItemInfo(_E, "RW", 130, (0, 1023), unit="0.229 rev/min"),
    "Position P Gain": ItemInfo(_R, "RW", 900, _GAIN),
}

_X540_EXTRA = {
    **{f"External Port Mode {i}": ItemInfo(_E, "RW", 3, (0, 3)) for i in (1, 2, 3)},
    **{f"External Port Data {i}": ItemInfo(_R, "RW", None) for i in (1, 2, 3)},
}

_XM540_W270 = {
    **_XM430_W350,
    **_X540_EXTRA,
    "Model Number": ItemInfo(_E, "R", 1120),
    "Current Limit": ItemInfo(_E, "RW", 2047, (0, 2047), unit="2.69 mA"),
    "Velocity Limit": ItemInfo(_E, "RW", 128, (0, 1023), unit="0.229 rev/min"),
}

_XM540_W150 = {
    **_XM540_W270,
    "Model Number": ItemInfo(_E, "R", 1130),
    "Velocity Limit": ItemInfo(_E, "RW", 230, (0, 1023), unit="0.229 rev/min"),
}

_XL330_M288 = {
    **_XM430_W350,
    "Model Number": ItemInfo(_E, "R", 1200),
    "Baud Rate": ItemInfo(_E, "RW", 1, (0, 6)),
    "Protocol Type": ItemInfo(_E, "RW", 2, (2, 22)),
    "Temperature Limit": ItemInfo(_E, "RW", 70, (0, 100), unit="1 degC"),
    "Max Voltage Limit": ItemInfo(_E, "RW", 70, (31, 70), unit="0.1 V"),
    "Min Voltage Limit": ItemInfo(_E, "RW", 35, (31, 70), unit="0.1 V"),
    "Current Limit": ItemInfo(_E, "RW", 1750, (0, 1750), unit="1 mA"),
    "Velocity Limit": ItemInfo(_E, "RW", 445, (0, 2047), unit="0.229 rev/min"),
    "PWM Slope": ItemInfo(_E, "RW", 140, (1, 255), unit="1.977 mV/ms"),
    "Shutdown": ItemInfo(_E, "RW", 53),
    "Velocity I Gain": ItemInfo(_R, "RW", 1600, _GAIN),
    "Velocity P Gain": ItemInfo(_R, "RW", 180, _GAIN),
    "Position P Gain": ItemInfo(_R, "RW", 400, _GAIN),
    "Goal Current": ItemInfo(_R, "RW", None, ("-Current Limit", "Current Limit"), signed=True, unit="1 mA"),
    "Present Current": ItemInfo(_R, "R", None, signed=True, unit="1 mA"),
}

# XL330-M077-T (Model Number 1190): the XL330-M288 table with its own speed limit and gains (e-Manual
# docs/en/dxl/x/xl330-m077.md and docs/kr/dxl/x/xl330-m077-t.md agree; an older draft page, xl330_m077.md, lists
# Current Limit 1150, Velocity I 1600 / P 300 and Position I 0 instead).
_XL330_M077 = {
    **_XL330_M288,
    "Model Number": ItemInfo(_E, "R", 1190),
    "Velocity Limit": ItemInfo(_E, "RW", 1620, (0, 2047), unit="0.229 rev/min"),
    "Velocity I Gain": ItemInfo(_R, "RW", 400, _GAIN),
    "Velocity P Gain": ItemInfo(_R, "RW", 40, _GAIN),
    "Position I Gain": ItemInfo(_R, "RW", 400, _GAIN),
}

#: ``DATA[model_name][sdk_item_name]`` for the models in :data:`armctl.model.servos.SERVO_MODELS`.
DATA: dict[str, dict[str, ItemInfo]] = {
    "XM430-W350": _XM430_W350,
    "XM430-W210": _XM430_W210,
    "XH430-W350": _XH430_W350,
    "XL430-W250": _XL430_W250,
    "XM540-W270": _XM540_W270,
    "XM540-W150": _XM540_W150,
    "XL330-M288": _XL330_M288,
    "XL330-M077": _XL330_M077,
}

#: Indirect Address/Data blocks: ``(first address item, first data item, count, address range)``. The
#: anchors are SDK item names, so the addresses come from the SDK file; entry ``k`` of a block is at
#: ``anchor + 2k`` (address, 2 bytes, default = address of its data byte) and ``anchor + k`` (data, 1 byte,
#: default 0). On the 430/540 models the second block (Indirect Address 29 ~ 56) is the SDK's
#: "Indirect Address Read"/"Indirect Data Read" alias. XL330-M288 has 20 entries. Note: the SDK's
#: xl330_m288.model places Indirect Data 1 at 224 while the e-Manual (and the SDK's own fw52 file) say 208;
#: the SDK file is what armctl uses, so it is followed here.
INDIRECT_BLOCKS: dict[str, tuple[tuple[str, str, int, tuple[int, int]], ...]] = {
    **{
        name: (
            ("Indirect Address 1", "Indirect Data 1", 28, (64, 661)),
            ("Indirect Address Read", "Indirect Data Read", 28, (64, 661)),
        )
        for name in ("XM430-W350", "XM430-W210", "XH430-W350", "XL430-W250", "XM540-W270", "XM540-W150")
    },
    "XL330-M288": (("Indirect Address 1", "Indirect Data 1", 20, (64, 227)),),
    "XL330-M077": (("Indirect Address 1", "Indirect Data 1", 20, (64, 227)),),  # SDK file identical to xl330_m288
}
