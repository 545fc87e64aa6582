"""What :meth:`DynamixelBackend.connect` checks and sets before the arm may move (ROBOTIS e-Manual, X-series).

In order: every configured servo answers Ping with the configured model (one error lists every missing id and every
wrong model); a calibration file matches the servos it was recorded with (id, model, firmware); no servo has a
latched Hardware Error Status; no configured servo shadows another (Secondary(Shadow) ID: armctl drives both servos
of a joint itself). Then the EEPROM settings (writable only with torque off): Operating Mode (Position, or Extended
Position only where the config asks), Drive Mode (velocity-based profile, no "torque on by goal update"), Return
Delay Time, Min/Max Position Limit = the joint limits in ticks. A servo whose EEPROM disagrees is written when its
torque is off and the backend may write EEPROM, and refused with a message otherwise (turning torque off to write
it would drop the arm). Then the RAM settings: Status Return Level 2, Bus Watchdog cleared, Profile Velocity and
Profile Acceleration from the joint limits, Feedforward 1st/2nd Gain (see :func:`feedforward_units`).

Addresses and sizes come from :func:`armctl.model.servos.control_table` (the SDK's model files), signedness from
:mod:`armctl.dynamixel.control_table_data`; :class:`Registers` checks that every servo of the arm shares them, as one Sync
Read/Write needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.link import Link, PingReply, describe_status
from armctl.dynamixel.servo_map import Channel, ServoMap
from armctl.errors import BackendError
from armctl.model.servos import ServoModel, control_table, model_by_number

__all__ = [
    "Item",
    "Registers",
    "SetupOptions",
    "identify",
    "read_settings",
    "check_hardware_errors",
    "apply_eeprom",
    "apply_ram",
    "profile_units",
    "feedforward_units",
    "feedforward_si",
    "switch_torque",
    "clip_to_range",
]


class Item(Enum):
    """Control-table items armctl uses; values are the item names in the SDK's model files."""

    RETURN_DELAY_TIME = "Return Delay Time"
    DRIVE_MODE = "Drive Mode"
    OPERATING_MODE = "Operating Mode"
    SECONDARY_ID = "Secondary(Shadow) ID"
    MAX_POSITION_LIMIT = "Max Position Limit"
    MIN_POSITION_LIMIT = "Min Position Limit"
    TORQUE_ENABLE = "Torque Enable"
    STATUS_RETURN_LEVEL = "Status Return Level"
    HARDWARE_ERROR_STATUS = "Hardware Error Status"
    BUS_WATCHDOG = "Bus Watchdog"
    FEEDFORWARD_2ND_GAIN = "Feedforward 2nd Gain"
    FEEDFORWARD_1ST_GAIN = "Feedforward 1st Gain"
    PROFILE_ACCELERATION = "Profile Acceleration"
    PROFILE_VELOCITY = "Profile Velocity"
    GOAL_POSITION = "Goal Position"
    PRESENT_CURRENT = "Present Current"  # "Present Load" on models without current sensing (same place)
    PRESENT_VELOCITY = "Present Velocity"
    PRESENT_POSITION = "Present Position"


_ALIASES = {Item.PRESENT_CURRENT: ("Present Current", "Present Load")}
POSITION_MODE, EXTENDED_POSITION_MODE = 3, 4
_EEPROM_ITEMS = (
    Item.RETURN_DELAY_TIME,
    Item.DRIVE_MODE,
    Item.OPERATING_MODE,
    Item.SECONDARY_ID,
    Item.MAX_POSITION_LIMIT,
    Item.MIN_POSITION_LIMIT,
)
_RAM_ITEMS = (Item.TORQUE_ENABLE, Item.STATUS_RETURN_LEVEL, Item.HARDWARE_ERROR_STATUS)


class Registers:
    """Address, size and signedness of each :class:`Item`, shared by every model in ``models`` (ServoModels)."""

    def __init__(self, models: Iterable[ServoModel]) -> None:
        models = {m.name: m for m in models}
        self._where: dict[Item, tuple[int, int, bool]] = {}
        for item in Item:
            seen = set()
            for name in models:
                table, data = control_table(name), ctd.DATA[name]
                entry = next((n for n in _ALIASES.get(item, (item.value,)) if n in table), None)
                if entry is None:
                    raise BackendError(f"{name} has no {item.value} item in its control table")
                info = data.get(entry)
                seen.add((table[entry].address, table[entry].size, bool(info and info.signed)))
            if len(seen) > 1:
                raise BackendError(
                    f"the servo models {', '.join(models)} place {item.value} differently "
                    f"({sorted(seen)}); one Sync Read/Write cannot serve them all"
                )
            self._where[item] = seen.pop()

    @classmethod
    def of(cls, servo_map: ServoMap) -> Registers:
        """The registers of every servo in ``servo_map``."""
        return cls(c.model for c in servo_map.channels)

    def address(self, item: Item) -> int:
        return self._where[item][0]

    def size(self, item: Item) -> int:
        return self._where[item][1]

    def span(self, items: Iterable[Item]) -> tuple[int, int]:
        """``(start address, length)`` of the contiguous block covering ``items``."""
        items = list(items)
        start = min(self.address(i) for i in items)
        return start, max(self.address(i) + self.size(i) for i in items) - start

    def decode(self, block: bytes, start: int, item: Item) -> int:
        address, size, signed = self._where[item]
        return int.from_bytes(block[address - start : address - start + size], "little", signed=signed)

    def encode(self, item: Item, value: int) -> bytes:
        _, size, signed = self._where[item]
        return int(value).to_bytes(size, "little", signed=signed)


@dataclass(frozen=True)
class SetupOptions:
    """``return_delay_us`` (0 ~ 508, 2 us steps); ``write_eeprom``: fix disagreeing EEPROM settings (torque off)
    rather than refuse."""

    return_delay_us: int = 0
    write_eeprom: bool = True


def _model_name(number: int) -> str:
    model = model_by_number(number)
    return f"{model.name} (model number {number})" if model else f"model number {number}"


def identify(link: Link, servo_map: ServoMap) -> dict[int, PingReply]:
    """Ping every servo of the map; one :class:`BackendError` lists every missing id and every wrong model."""
    replies: dict[int, PingReply] = {}
    missing: list[Channel] = []
    wrong: list[str] = []
    for c in servo_map.channels:
        reply = link.ping(c.servo_id)
        if reply is None:
            missing.append(c)
            continue
        replies[c.servo_id] = reply
        if reply.model_number and reply.model_number != c.model.model_number:
            wrong.append(
                f"{c.label} is {_model_name(reply.model_number)}, the config says {c.model.name} "
                f"({c.model.model_number})"
            )
    if missing or wrong:
        parts = []
        if missing:
            parts.append("missing (no answer to Ping): " + ", ".join(c.label for c in missing))
        if wrong:
            parts.append("wrong model: " + "; ".join(wrong))
        first = missing[0].servo_id if missing else None
        raise BackendError(
            f"the servos on {link.port_name} at {link.baudrate} bps do not match the config: " + " | ".join(parts),
            servo_id=first,
        )
    return replies


def read_settings(link: Link, regs: Registers, servo_map: ServoMap) -> dict[int, dict[Item, int]]:
    """The EEPROM and RAM items connect() checks, per servo id (two Sync Reads)."""
    out: dict[int, dict[Item, int]] = {i: {} for i in servo_map.ids}
    for items in (_EEPROM_ITEMS, _RAM_ITEMS):
        start, length = regs.span(items)
        replies = link.sync_read(link.sync_reader(start, length, servo_map.ids), what="the servo settings")
        for servo_id, (data, _) in replies.items():
            out[servo_id].update({item: regs.decode(data, start, item) for item in items})
    return out


def check_hardware_errors(servo_map: ServoMap, settings: Mapping[int, Mapping[Item, int]]) -> None:
    """Refuse to start while any servo has a latched Hardware Error Status (one error lists them all)."""
    faulted = [
        (servo_map.channel(i), s[Item.HARDWARE_ERROR_STATUS])
        for i, s in settings.items()
        if s[Item.HARDWARE_ERROR_STATUS]
    ]
    if faulted:
        text = "; ".join(f"{c.label}: {describe_status(0x80, hw)}" for c, hw in faulted)
        ids = " ".join(str(c.servo_id) for c, _ in faulted)
        raise BackendError(
            f"servo hardware error latched: {text} (clear it with `armctl reboot --id N` for "
            f"N in {ids} once the cause is removed)",
            servo_id=faulted[0][0].servo_id,
            joint=faulted[0][0].name,
        )


def _wanted_eeprom(c: Channel, current: Mapping[Item, int], options: SetupOptions) -> dict[Item, int]:
    wanted = {
        Item.OPERATING_MODE: EXTENDED_POSITION_MODE if c.extended else POSITION_MODE,
        Item.DRIVE_MODE: current[Item.DRIVE_MODE] & ~(ctd.DRIVE_MODE_TIME_BASED | ctd.DRIVE_MODE_TORQUE_ON_BY_GOAL),
        Item.RETURN_DELAY_TIME: min(254, max(0, round(options.return_delay_us / ctd.RETURN_DELAY_UNIT_US))),
    }
    if not c.extended:  # Extended Position mode ignores the position limits
        wanted[Item.MIN_POSITION_LIMIT], wanted[Item.MAX_POSITION_LIMIT] = c.tick_range
    return wanted


def apply_eeprom(
    link: Link, regs: Registers, servo_map: ServoMap, settings: Mapping[int, Mapping[Item, int]], options: SetupOptions
) -> list[str]:
    """Write the EEPROM settings that disagree with the config, or refuse (see module docstring). Returns the
    changes made, as text."""
    shadows = [
        f"{servo_map.channel(i).label} shadows servo {s[Item.SECONDARY_ID]}"
        for i, s in settings.items()
        if s[Item.SECONDARY_ID] in servo_map and s[Item.SECONDARY_ID] != i
    ]
    if shadows:
        raise BackendError(
            "armctl drives each servo itself, but "
            + "; ".join(shadows)
            + " (Secondary(Shadow) ID): set it to 255 with torque off"
        )
    changes: list[tuple[Channel, Item, int, int]] = []
    for servo_id, current in settings.items():
        c = servo_map.channel(servo_id)
        for item, value in _wanted_eeprom(c, current, options).items():
            if current[item] != value:
                changes.append((c, item, current[item], value))
    if not changes:
        return []
    text = [f"{c.label}: {item.value} {old} -> {new}" for c, item, old, new in changes]
    if not options.write_eeprom:
        raise BackendError(
            "EEPROM settings disagree with the config (and writing them was not allowed): " + "; ".join(text),
            servo_id=changes[0][0].servo_id,
            joint=changes[0][0].name,
        )
    torqued = sorted({c.servo_id for c, *_ in changes if settings[c.servo_id][Item.TORQUE_ENABLE]})
    if torqued:
        raise BackendError(
            "EEPROM settings disagree with the config and can only be written with torque off, "
            f"which would drop the arm (torque is on at servo {', '.join(map(str, torqued))}): "
            + "; ".join(text)
            + ". Support the arm, turn torque off (`armctl reboot CONFIG "
            "--force`) and connect again",
            servo_id=torqued[0],
        )
    order = {item: k for k, item in enumerate(_EEPROM_ITEMS)}
    order[Item.OPERATING_MODE] = -1  # a mode change first: it can reset other settings on some firmware
    for c, item, _, new in sorted(changes, key=lambda ch: (ch[0].servo_id, order[ch[1]])):
        _checked_write(link, regs, c, item, new)
    return text


def profile_units(max_velocity: float, max_acceleration: float) -> tuple[int, int]:
    """``(Profile Velocity, Profile Acceleration)`` register values for limits in rad/s and rad/s² (never 0,
    which would mean unlimited)."""
    rpm = max_velocity * 60.0 / (2.0 * math.pi)
    rpm2 = max_acceleration * 3600.0 / (2.0 * math.pi)
    return (
        min(32_767, max(1, round(rpm / ctd.VELOCITY_UNIT_RPM))),
        min(32_767, max(1, round(rpm2 / ctd.ACCELERATION_UNIT_RPM2))),
    )


# Feed-forward gains (ROBOTIS e-Manual, X-series, "Position PID Gain, Feedforward 1st/2nd Gains (88, 90)"): the
# position controller adds KFF1st · (desired velocity) + KFF2nd · (desired acceleration) to its PWM output, the
# desired values coming from its own trajectory (Velocity Trajectory), with KFF = register / 4. The e-Manual gives
# no units for the desired velocity/acceleration (ROBOTIS: tune by experiment); armctl takes them in the control
# table's own units, Velocity Trajectory / Profile Velocity (0.229 rev/min) and Profile Acceleration
# (214.577 rev/min²), with PWM 885 = the stall torque. The virtual bus's twin (armctl.twin.bus_physics) reads the
# registers the same way, through feedforward_si.
FEEDFORWARD_DIVISOR, PWM_FULL_SCALE, FEEDFORWARD_MAX = 4.0, 885.0, 16_383
_VEL_UNIT = ctd.VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0  # rad/s per Velocity Trajectory unit
_ACC_UNIT = ctd.ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0  # rad/s² per Profile Acceleration unit


def feedforward_units(velocity_gain: float, acceleration_gain: float, stall_torque: float) -> tuple[int, int]:
    """``(Feedforward 1st Gain, Feedforward 2nd Gain)`` register values for a servo of ``stall_torque`` N·m that
    should add ``velocity_gain`` N·m per rad/s and ``acceleration_gain`` N·m per rad/s² (kg·m²) of desired motion,
    rounded and clamped to 0 ~ 16,383."""
    per_pwm = stall_torque / PWM_FULL_SCALE

    def reg(gain: float, unit: float) -> int:
        return min(FEEDFORWARD_MAX, max(0, round(FEEDFORWARD_DIVISOR * gain * unit / per_pwm)))

    return reg(velocity_gain, _VEL_UNIT), reg(acceleration_gain, _ACC_UNIT)


def feedforward_si(ff1: int, ff2: int, stall_torque: float) -> tuple[float, float]:
    """The inverse of :func:`feedforward_units`: (N·m per rad/s, N·m per rad/s²) of register values."""
    per_pwm = stall_torque / PWM_FULL_SCALE
    return (ff1 / FEEDFORWARD_DIVISOR * per_pwm / _VEL_UNIT, ff2 / FEEDFORWARD_DIVISOR * per_pwm / _ACC_UNIT)


def apply_ram(
    link: Link,
    regs: Registers,
    servo_map: ServoMap,
    settings: Mapping[int, Mapping[Item, int]],
    limits: Mapping[int, tuple[float, float]],
    feedforward: Mapping[int, tuple[int, int]] | None = None,
) -> None:
    """Status Return Level 2, Bus Watchdog 0 (clears a fired watchdog), profile velocity/acceleration from
    ``limits`` ({id: (max velocity rad/s, max acceleration rad/s²)}), and Feedforward 1st/2nd Gain from
    ``feedforward`` ({id: (1st, 2nd)} register values; servos not in it are left as they are)."""
    for c in servo_map.channels:
        if settings[c.servo_id][Item.STATUS_RETURN_LEVEL] != 2:
            link.write_no_reply(
                c.servo_id, regs.address(Item.STATUS_RETURN_LEVEL), regs.encode(Item.STATUS_RETURN_LEVEL, 2)
            )
        _checked_write(link, regs, c, Item.BUS_WATCHDOG, 0)
        velocity, acceleration = profile_units(*limits[c.servo_id])
        start, _ = regs.span((Item.PROFILE_ACCELERATION, Item.PROFILE_VELOCITY))
        data = regs.encode(Item.PROFILE_ACCELERATION, acceleration) + regs.encode(Item.PROFILE_VELOCITY, velocity)
        _check(c, link.write(c.servo_id, start, data, what="Profile Acceleration/Velocity"), "Profile settings")
        if feedforward is not None and c.servo_id in feedforward:
            ff1, ff2 = feedforward[c.servo_id]
            start, _ = regs.span((Item.FEEDFORWARD_2ND_GAIN, Item.FEEDFORWARD_1ST_GAIN))
            data = regs.encode(Item.FEEDFORWARD_2ND_GAIN, ff2) + regs.encode(Item.FEEDFORWARD_1ST_GAIN, ff1)
            _check(c, link.write(c.servo_id, start, data, what="Feedforward 2nd/1st Gain"), "Feedforward gains")


def _checked_write(link: Link, regs: Registers, c: Channel, item: Item, value: int) -> None:
    error = link.write(c.servo_id, regs.address(item), regs.encode(item, value), what=item.value)
    _check(c, error, f"{item.value} := {value}")


def _check(c: Channel, error: int, what: str) -> None:
    if error:
        raise BackendError(f"{c.label} refused {what}: {describe_status(error)}", servo_id=c.servo_id, joint=c.name)


# ------------------------------------------------------------------------------------------------ torque


def clip_to_range(servo_map: ServoMap, ticks: NDArray[np.int64]) -> NDArray[np.int64]:
    """``ticks`` (map order) inside each servo's :attr:`~armctl.dynamixel.servo_map.Channel.tick_range`."""
    ranges = np.array([c.tick_range for c in servo_map.channels])
    return np.clip(ticks, ranges[:, 0], ranges[:, 1])


def switch_torque(
    link: Link,
    regs: Registers,
    servo_map: ServoMap,
    on: bool,
    present: Callable[[], NDArray[np.int64]] | None,
    on_status: Callable[[int, int], None],
) -> dict[int, int] | None:
    """Torque on or off on every servo at once (one Sync Write, checked by one Sync Read); returns the goals
    written, ``{id: tick}``, for torque on. X-series servos head for Goal Position the moment torque comes on, so
    torque on first writes Goal Position := ``present()`` (within the position limits, which a servo would refuse,
    keeping a stale goal) and confirms it: nothing jumps, and the few ms from reading to torque on is all the
    motion a moving (falling) joint can make. ``on_status(id, error)`` handles a status error byte (it raises)."""
    ids = servo_map.ids
    goals = None
    if on:
        assert present is not None
        ticks = clip_to_range(servo_map, present()).tolist()
        _sync_write_item(link, regs, Item.GOAL_POSITION, ids, ticks)
        taken = _sync_read_item(link, regs, servo_map, Item.GOAL_POSITION, on_status)
        refused = [i for i, g in zip(ids, ticks) if taken[i] != g]
        if refused:
            c = servo_map.channel(refused[0])
            raise BackendError(
                f"{', '.join(servo_map.channel(i).label for i in refused)} did not take Goal Position "
                ":= Present Position; torque stays off",
                servo_id=c.servo_id,
                joint=c.name,
            )
        goals = dict(zip(ids, ticks))
    _sync_write_item(link, regs, Item.TORQUE_ENABLE, ids, [1 if on else 0] * len(ids))
    state = _sync_read_item(link, regs, servo_map, Item.TORQUE_ENABLE, on_status)
    wrong = [i for i in ids if bool(state[i]) != bool(on)]
    if wrong:
        c = servo_map.channel(wrong[0])
        raise BackendError(
            f"{', '.join(servo_map.channel(i).label for i in wrong)} did not turn torque {'on' if on else 'off'}",
            servo_id=c.servo_id,
            joint=c.name,
        )
    return goals


def _sync_write_item(link: Link, regs: Registers, item: Item, ids: tuple[int, ...], values: list[int]) -> None:
    writer = link.sync_writer(regs.address(item), regs.size(item))
    for servo_id, value in zip(ids, values):
        writer.addParam(servo_id, list(regs.encode(item, value)))
    link.sync_write(writer)


def _sync_read_item(
    link: Link, regs: Registers, servo_map: ServoMap, item: Item, on_status: Callable[[int, int], None]
) -> dict[int, int]:
    start = regs.address(item)
    reader = link.sync_reader(start, regs.size(item), servo_map.ids)
    out = {}
    for servo_id, (data, error) in link.sync_read(reader, what=item.value).items():
        if error:
            on_status(servo_id, error)
        out[servo_id] = regs.decode(data, start, item)
    return out
