"""What :meth:`DynamixelBackend.connect` checks and sets before the arm may move (ROBOTIS e-Manual, X-series).

In order: every configured servo answers Ping with the configured model (one error lists every missing id and every
wrong model); a calibration file matches the servos it was recorded with (id, model, firmware); no servo has a
latched Hardware Error Status; no configured servo shadows another (Secondary(Shadow) ID: armctl drives both servos
of a joint itself); the Drive Mode reverse bits of a joint's two servos agree with the sense the servo map counts
the secondary's ticks in (:func:`check_secondary_directions`). Then the EEPROM settings (writable only with torque off): Operating Mode (Position, or Extended
Position only where the config asks), Drive Mode (velocity-based profile, no "torque on by goal update"), Return
Delay Time, Min/Max Position Limit = the joint limits in ticks. A servo whose EEPROM disagrees is written when its
torque is off and the backend may write EEPROM, and refused with a message otherwise (turning torque off to write
it would drop the arm). Then the RAM settings: Status Return Level 2, Bus Watchdog cleared, Profile Velocity and
Profile Acceleration from the joint limits, Feedforward 1st/2nd Gain (see :mod:`armctl.dynamixel.units`).

The servos' own protections (:func:`apply_protections`, EEPROM too, same write rules): Shutdown must latch at
least overheating, electrical shock and overload (:data:`SHUTDOWN_REQUIRED`, the factory 0x34: without them an
overload latches nothing and the servo keeps driving into the stall); Temperature Limit no higher, Max Voltage
Limit no higher and Min Voltage Limit no lower than the e-Manual's factory default for the model. A servo outside
them is set back (other Shutdown bits the user added are kept), or the connection refused: running with a
servo's protection off is not a warning's worth. PWM Limit and Current Limit are the user's to lower (a gentle
gripper) and cannot exceed their factory default, which is their range's top: they are not changed.

Addresses, sizes and signedness come from :class:`armctl.dynamixel.control_table.Registers`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from armctl.dynamics.bodies import axis_inertia
from armctl.dynamics.drives import drives
from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import ControlItem, ControlMode, Item, Registers, control_table
from armctl.dynamixel.hints import Hint
from armctl.dynamixel.link import Link, PingReply, describe_status
from armctl.dynamixel.protocol2 import HardwareError
from armctl.dynamixel.servo_map import Channel, Role, ServoMap
from armctl.dynamixel.units import feedforward_units, profile_units
from armctl.errors import BackendError
from armctl.model.servos import model_by_number

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "SetupOptions",
    "identify",
    "read_settings",
    "check_hardware_errors",
    "apply_eeprom",
    "apply_ram",
    "profile_limits",
    "feedforward_gains",
    "GRIPPER_ACCELERATION_FACTOR",
    "SHUTDOWN_REQUIRED",
    "apply_protections",
    "check_secondary_directions",
]

GRIPPER_ACCELERATION_FACTOR = 4.0  # gripper profile acceleration = this × its max velocity per second
SHUTDOWN_REQUIRED = int(HardwareError.OVERHEATING | HardwareError.ELECTRICAL_SHOCK | HardwareError.OVERLOAD)  # 0x34
# item name -> whether a value above (+1) or below (-1) the factory default is unsafe
_PROTECTION_LIMITS = {"Temperature Limit": +1, "Max Voltage Limit": +1, "Min Voltage Limit": -1}
_PROTECTION_ITEMS = ("Shutdown", *_PROTECTION_LIMITS)

_EEPROM_ITEMS = (
    Item.RETURN_DELAY_TIME,
    Item.DRIVE_MODE,
    Item.OPERATING_MODE,
    Item.SECONDARY_ID,
    Item.MAX_POSITION_LIMIT,
    Item.MIN_POSITION_LIMIT,
)
_RAM_ITEMS = (Item.TORQUE_ENABLE, Item.STATUS_RETURN_LEVEL, Item.HARDWARE_ERROR_STATUS)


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
        raise BackendError(
            f"servo hardware error latched: {text}",
            servo_id=faulted[0][0].servo_id,
            joint=faulted[0][0].name,
            hint=Hint.REBOOT,
        )


def _wanted_eeprom(c: Channel, current: Mapping[Item, int], options: SetupOptions) -> dict[Item, int]:
    wanted = {
        Item.OPERATING_MODE: ControlMode.EXTENDED_POSITION if c.extended else ControlMode.POSITION,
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
    check_secondary_directions(servo_map, settings)
    changes: list[tuple[Channel, Item, int, int]] = []
    for servo_id, current in settings.items():
        c = servo_map.channel(servo_id)
        for item, value in _wanted_eeprom(c, current, options).items():
            if current[item] != value:
                changes.append((c, item, current[item], value))
    if not changes:
        return []
    text = [f"{c.label}: {item.value} {old} -> {new}" for c, item, old, new in changes]
    _check_writable(
        changes,
        settings,
        text,
        options,
        refused="EEPROM settings disagree with the config (and writing them was not allowed): ",
        torque_on="EEPROM settings disagree with the config and can only be written with torque off, ",
    )
    order = {item: k for k, item in enumerate(_EEPROM_ITEMS)}
    order[Item.OPERATING_MODE] = -1  # a mode change first: it can reset other settings on some firmware
    for c, item, _, new in sorted(changes, key=lambda ch: (ch[0].servo_id, order[ch[1]])):
        _checked_write(link, regs, c, item, new)
    return text


def check_secondary_directions(servo_map: ServoMap, settings: Mapping[int, Mapping[Item, int]]) -> None:
    """Refuse a joint whose two servos would fight: mounted mirrored, a secondary with its primary's Drive Mode
    reverse bit counts ticks against it, one with the opposite bit (Interbotix's factory setting) counts them the
    same way, and the map's signs (``direction``, ``secondary_direction``) must say the same. Never written, even
    where EEPROM may be: flipping the bit mirrors the servo's Present Position, so its zero tick (config or
    calibration) would be wrong; which of the config and the servo is right is the user's call."""
    for c in servo_map.channels:
        if c.role is not Role.SECONDARY:
            continue
        primary = next(p for p in servo_map.channels if p.role is Role.PRIMARY and p.index == c.index)
        bits = [settings[x.servo_id][Item.DRIVE_MODE] & ctd.DRIVE_MODE_REVERSE for x in (primary, c)]
        counts_along = bits[0] != bits[1]
        if counts_along == (c.sign == primary.sign):
            continue
        counted = "the same way as" if counts_along else "against"
        said = "the same way" if c.sign == primary.sign else "against it"
        raise BackendError(
            f"{c.label} and {primary.label} would fight: their Drive Mode reverse bits are {bits[1]} and {bits[0]}, "
            f"so, mounted mirrored, servo {c.servo_id} counts ticks {counted} servo {primary.servo_id}, but the "
            f"config says {said} (secondary_direction = {c.sign}, direction = {primary.sign}): set "
            f"secondary_direction = {-c.sign} in joint {c.name}'s [joints.servo] (the servos as they are), or "
            f"write Drive Mode bit 0 of servo {c.servo_id} := {1 - bits[1]} with torque off and calibrate again",
            servo_id=c.servo_id,
            joint=c.name,
        )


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


def profile_limits(arm: Arm, servo_map: ServoMap) -> dict[int, tuple[float, float]]:
    """``{id: (max velocity rad/s, max acceleration rad/s²)}`` for each servo's profile: its joint's limits (of the
    shaft: a prismatic joint's through its lead), and
    the gripper's max velocity with :data:`GRIPPER_ACCELERATION_FACTOR` × it per second."""
    out = {}
    for c in servo_map.channels:
        if c.index < arm.n:  # the servo shaft's rates: a prismatic joint's m/s turned by its lead
            k = c.shaft_per_unit
            out[c.servo_id] = (k * float(arm.max_velocity[c.index]), k * float(arm.max_acceleration[c.index]))
        else:
            assert arm.gripper is not None  # a channel past the joints is the gripper's
            v = arm.gripper.max_velocity
            out[c.servo_id] = (v, GRIPPER_ACCELERATION_FACTOR * v)
    return out


def feedforward_gains(arm: Arm, servo_map: ServoMap, scale: float = 1.0) -> dict[int, tuple[int, int]]:
    """``{id: (Feedforward 1st Gain, Feedforward 2nd Gain)}`` for each joint servo (the gripper's are left
    alone): ``scale`` × the arm's nominal drive model (:mod:`armctl.dynamics.drives`): velocity gain = back-EMF
    line + gearbox friction, acceleration gain = reflected rotor inertia + the inertia the joint carries at the
    home pose (config geometry and e-Manual masses), split equally between a joint's servos. A starting point for
    a real arm, to be tuned there (the e-Manual leaves the gains' units open); ``scale=0`` gives zeros (the
    factory setting)."""
    out = {}
    arm_drives, inertia = drives(arm), axis_inertia(arm, arm.home)
    for c in servo_map.channels:
        if c.index >= arm.n:
            continue
        d = arm_drives[c.index]
        velocity = scale * (d.damping + d.friction) / d.count
        acceleration = scale * (d.armature + inertia[c.index]) / d.count
        out[c.servo_id] = feedforward_units(velocity, acceleration, c.model.stall_torque)
    return out


def _checked_write(link: Link, regs: Registers, c: Channel, item: Item, value: int) -> None:
    """Write ``item`` := ``value`` to servo ``c`` and raise :class:`BackendError` if the servo refuses it."""
    error = link.write(c.servo_id, regs.address(item), regs.encode(item, value), what=item.value)
    _check(c, error, f"{item.value} := {value}")


def _check(c: Channel, error: int, what: str) -> None:
    if error:
        raise BackendError(f"{c.label} refused {what}: {describe_status(error)}", servo_id=c.servo_id, joint=c.name)


def apply_protections(
    link: Link, servo_map: ServoMap, settings: Mapping[int, Mapping[Item, int]], options: SetupOptions
) -> list[str]:
    """Check (and with ``options.write_eeprom``, with torque off, set) each servo's Shutdown and temperature and
    voltage limits (module docstring); refuse otherwise. One Sync Read covers the items. Returns the changes made."""
    tables = {c.servo_id: control_table(c.model.name) for c in servo_map.channels}
    addresses = [
        (t[name].address, t[name].address + t[name].size) for t in tables.values() for name in _PROTECTION_ITEMS
    ]
    start, end = min(a for a, _ in addresses), max(b for _, b in addresses)
    replies = link.sync_read(link.sync_reader(start, end - start, servo_map.ids), what="the servo protections")
    changes: list[tuple[Channel, str, int, int]] = []
    for c in servo_map.channels:
        table, data = tables[c.servo_id], replies[c.servo_id][0]
        shutdown = _item_in(table, data, start, "Shutdown")
        if shutdown & SHUTDOWN_REQUIRED != SHUTDOWN_REQUIRED:
            changes.append((c, "Shutdown", shutdown, shutdown | SHUTDOWN_REQUIRED))
        for name, unsafe in _PROTECTION_LIMITS.items():
            default, now = table[name].info.default, _item_in(table, data, start, name)
            if default is not None and (now - default) * unsafe > 0:
                changes.append((c, name, now, default))
    if not changes:
        return []
    text = [f"{c.label}: {name} {old} -> {new}" for c, name, old, new in changes]
    _check_writable(
        changes,
        settings,
        text,
        options,
        refused="servo protections are off or beyond the factory limits (and writing them was not allowed): ",
        torque_on="servo protections are off or beyond the factory limits and can only be set with torque off, ",
    )
    for c, name, _, new in changes:
        it = tables[c.servo_id][name]
        _check(c, link.write(c.servo_id, it.address, it.encode(new), what=name), f"{name} := {new}")
    return text


def _check_writable(
    changes: Sequence[tuple[Channel, Any, int, int]],
    settings: Mapping[int, Mapping[Item, int]],
    text: Sequence[str],
    options: SetupOptions,
    *,
    refused: str,
    torque_on: str,
) -> None:
    """Refuse EEPROM ``changes`` (channel, item, old, new) unless writing is allowed and every servo concerned has
    torque off (a write then would drop the arm); the messages start with ``refused`` / ``torque_on``."""
    if not options.write_eeprom:
        raise BackendError(refused + "; ".join(text), servo_id=changes[0][0].servo_id, joint=changes[0][0].name)
    torqued = sorted({c.servo_id for c, *_ in changes if settings[c.servo_id][Item.TORQUE_ENABLE]})
    if torqued:
        raise BackendError(
            torque_on
            + f"which would drop the arm (torque is on at servo {', '.join(map(str, torqued))}): "
            + "; ".join(text),
            servo_id=torqued[0],
            hint=Hint.TORQUE_OFF,
        )


def _item_in(table: Mapping[str, ControlItem], data: bytes, start: int, name: str) -> int:
    """Item ``name``'s value in ``data``, a block read from address ``start``."""
    it = table[name]
    return it.decode(data[it.address - start : it.address - start + it.size])
