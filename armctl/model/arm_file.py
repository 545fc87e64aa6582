"""Read and validate an arm description (TOML) into an :class:`~armctl.model.arm.Arm`.

The file speaks degrees and metres (see README, "Arm description schema"); the ``Arm`` speaks radians, metres
and seconds. A malformed file never produces an ``Arm``: every problem raises :class:`ConfigError` naming the
file and the key path (``joints[2].upper``).

Names (arm, joints, gripper) are identifiers (:data:`NAME_PATTERN`): they end up in MJCF, CSV headers and
messages, so they cannot carry quotes, separators, white space or control characters. Every number is finite
and inside a stated plausible range (the ``MAX_*``, ``MIN_*`` and ``*_RANGE`` constants), so that nothing downstream overflows or plans forever.
"""

from __future__ import annotations

import math
import re
import unicodedata
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import ConfigError
from armctl.files import quoted, shorten
from armctl.model.arm import Arm, Bus, DHConvention, Gripper, Joint, JointType, OperatingMode, Servo
from armctl.model.poses import parse_poses
from armctl.model.servos import SERVO_MODELS
from armctl.model.toml_table import TomlTable, read_toml, type_name
from armctl.model.workspace import Workspace, parse_workspace
from armctl.transforms import pose

__all__ = [
    "load_arm",
    "parse_arm",
    "NAME_PATTERN",
    "MAX_JOINTS",
    "MAX_LENGTH",
    "MAX_ANGLE",
    "MIN_RANGE",
    "VELOCITY_RANGE",
    "ACCELERATION_RANGE",
    "check_name",
]

# A letter or "_" first, then up to 63 letters, digits, "_", "." or "-". Letters and digits of any script
# (Python's \w; names in NFC form): unicode names round-trip through every file armctl writes, and \w already
# excludes what does harm (quotes, <>&, commas, "/", white space, control and bidi-format characters).
NAME_PATTERN = re.compile(r"[^\W\d][\w.-]{0,63}")
_NAME_RULE = "a letter or _ followed by at most 63 letters, digits, _ . or -"

# Plausible ranges of the numbers in a description, in its units (m, deg, deg/s, deg/s²): wide enough for any
# desk or industrial arm, narrow enough that no product or sum of them overflows a float.
MAX_JOINTS = 32  # a serial arm; the twin nests one body per joint, and MuJoCo's XML parser bounds the depth
MAX_LENGTH = 10.0  # m: |a|, |d|, |tool.xyz|, |base.xyz|
MAX_ANGLE = 3600.0  # deg (ten turns, extended position): |alpha|, |theta_offset|, |rpy|, limits, gripper angles
MIN_RANGE = 0.01  # deg: upper - lower, and a gripper's |open - closed|
VELOCITY_RANGE = (1e-3, 1e5)  # deg/s: max_velocity of a joint or the gripper
ACCELERATION_RANGE = (1e-3, 1e7)  # deg/s²: max_acceleration (the default, 4 × max_velocity, stays inside)
# A prismatic joint's values are in mm, mm/s and mm/s² (the same numeric ranges as deg, deg/s, deg/s²), its
# limits within ±MAX_LENGTH, its range at most MAX_TRAVEL; a servo's lead (mm of travel per revolution) in
# LEAD_RANGE (a fine M3 screw to a large belt pulley).
MAX_TRAVEL = 10_000.0  # mm: upper - lower of a prismatic joint
LEAD_RANGE = (0.1, 1000.0)  # mm per revolution


def check_name(name: str) -> str | None:
    """Why ``name`` is not a valid arm, joint or gripper name (None: it is)."""
    if unicodedata.normalize("NFC", name) != name:
        return "must be in Unicode NFC form"
    if NAME_PATTERN.fullmatch(name) is None:
        return f"must be {_NAME_RULE}"
    return None


def load_arm(path: str | Path) -> Arm:
    """Read and validate the arm description at ``path``. Raises :class:`ConfigError` naming file and key."""
    return parse_arm(read_toml(path), path)


class _Table(TomlTable):
    """A table of an arm description: :class:`~armctl.model.toml_table.TomlTable` plus the getters arms need."""

    def integer(self, name: str, default: int | None = None, *, lo: int, hi: int) -> int:
        value = self.get(name, required=default is None)
        if value is None:
            assert default is not None  # absent and not required: there is a default
            return int(default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {type_name(value)}")
        if not lo <= value <= hi:
            raise self.error(name, f"must be in [{lo}, {hi}], got {shorten(str(value), 20)}")
        return value

    def optional_integer(self, name: str, *, lo: int, hi: int) -> int | None:
        return self.integer(name, 0, lo=lo, hi=hi) if self.has(name) else self.get(name, required=False)

    def string(self, name: str, default: str | None = None) -> str:
        value = self.get(name, required=default is None)
        if value is None:
            assert default is not None  # absent and not required: there is a default
            return default
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {type_name(value)}")
        if not value.strip() and default is None:
            raise self.error(name, "must not be empty")
        return value

    def identifier(self, name: str, default: str | None = None) -> str:
        """A string obeying :data:`NAME_PATTERN`."""
        value = self.string(name, default)
        why = check_name(value)
        if why is not None:
            raise self.error(name, f"{quoted(value)} {why}")
        return value

    def bounded(self, name: str, lo: float, hi: float, unit: str, default: float | None = None) -> float:
        """A finite number in [lo, hi] (``unit`` for the message)."""
        value = self.number(name, default)
        if not lo <= value <= hi:
            raise self.error(name, f"must be in [{lo:g}, {hi:g}] {unit}, got {value:.6g}")
        return value

    def length(self, name: str, default: float | None = None) -> float:
        return self.bounded(name, -MAX_LENGTH, MAX_LENGTH, "m", default)

    def angle(self, name: str, default: float | None = None) -> float:
        return self.bounded(name, -MAX_ANGLE, MAX_ANGLE, "deg", default)

    def choice(self, name: str, enum: type[Enum], default: Enum | None = None) -> Any:
        value = self.string(name, None if default is None else default.value)
        try:
            return enum(value)
        except ValueError:
            valid = ", ".join(repr(e.value) for e in enum)
            raise self.error(name, f"unknown value {value!r}; valid: {valid}") from None

    def vector3(self, name: str, bound: float, unit: str) -> NDArray[np.float64]:
        """Three finite numbers, each within ±``bound`` ``unit`` (absent: zeros)."""
        value = self.get(name, required=False)
        if value is None:
            return np.zeros(3)
        if not isinstance(value, list) or len(value) != 3:
            raise self.error(name, "must be a list of 3 numbers")
        v = self.numbers(value, name, (3,))
        for i, x in enumerate(v):
            if abs(x) > bound:
                raise self.error(f"{name}[{i}]", f"must be in [{-bound:g}, {bound:g}] {unit}, got {x:.6g}")
        return v


def _parse_servo(t: _Table, prismatic: bool = False) -> Servo:
    """A ``[joints.servo]`` (or ``[gripper.servo]``) table; ``lead_mm`` is required on a prismatic joint's
    servo and refused elsewhere."""
    model_name = t.string("model")
    if model_name not in SERVO_MODELS:
        raise t.error("model", f"unknown servo model {model_name!r}; known: {', '.join(sorted(SERVO_MODELS))}")
    model = SERVO_MODELS[model_name]
    servo_id = t.integer("id", lo=0, hi=252)
    zero_tick = t.integer("zero_tick", model.center_tick, lo=-(2**31), hi=2**31 - 1)
    direction = t.integer("direction", 1, lo=-1, hi=1)
    if direction == 0:
        raise t.error("direction", "must be 1 or -1")
    secondary_id = t.optional_integer("secondary_id", lo=0, hi=252)
    if secondary_id is not None and secondary_id == servo_id:
        raise t.error("secondary_id", f"must differ from id ({servo_id})")
    secondary_zero_tick = t.integer("secondary_zero_tick", model.center_tick, lo=-(2**31), hi=2**31 - 1)
    if secondary_id is None and t.has("secondary_zero_tick"):
        raise t.error("secondary_zero_tick", "given without secondary_id")
    secondary_direction = t.integer("secondary_direction", -direction, lo=-1, hi=1)
    if secondary_direction == 0:
        raise t.error("secondary_direction", "must be 1 or -1")
    if secondary_id is None and t.has("secondary_direction"):
        raise t.error("secondary_direction", "given without secondary_id")
    mode = t.choice("operating_mode", OperatingMode, OperatingMode.POSITION)
    lead = None
    if prismatic:
        if not t.has("lead_mm"):
            raise t.error("lead_mm", "required for a prismatic joint's servo: mm of travel per servo revolution")
        lead = t.bounded("lead_mm", *LEAD_RANGE, "mm") / 1000.0
    elif t.has("lead_mm"):
        raise t.error(
            "lead_mm", "only a prismatic joint's servo has a lead (this servo turns a revolute joint or the gripper)"
        )
    t.finish()
    return Servo(
        servo_id,
        model,
        zero_tick,
        direction,
        secondary_id,
        secondary_zero_tick if secondary_id is not None else None,
        mode,
        lead,
        secondary_direction=secondary_direction if secondary_id is not None else None,
    )


def _rate(t: _Table, name: str, bounds: tuple[float, float], unit: str, default: float | None = None) -> float:
    """A positive velocity or acceleration within ``bounds``."""
    lo, hi = bounds
    value = t.number(name, default)
    if value <= 0:
        raise t.error(name, f"must be positive, got {value:.6g} {unit}")
    if not lo <= value <= hi:
        raise t.error(name, f"must be in [{lo:g}, {hi:g}] {unit}, got {value:.6g}")
    return value


def _parse_joint(t: _Table) -> Joint:
    name = t.identifier("name")
    kind = t.choice("type", JointType, JointType.REVOLUTE)
    prismatic = kind is JointType.PRISMATIC
    a, d = t.length("a"), t.length("d")
    alpha, offset = t.angle("alpha"), t.angle("theta_offset", 0.0)
    # q's own unit in the file: deg (revolute) or mm (prismatic); d stays the row's offset in m either way
    unit, rate_unit = ("mm", "mm/s") if prismatic else ("deg", "deg/s")
    if prismatic:
        bound, span_max, span_word = MAX_LENGTH * 1000.0, MAX_TRAVEL, f"{MAX_TRAVEL:g} mm of travel"
    else:
        bound, span_max, span_word = MAX_ANGLE, 720.0, "two turns"
    lower, upper = t.bounded("lower", -bound, bound, unit), t.bounded("upper", -bound, bound, unit)
    if lower >= upper:
        raise t.error("upper", f"must be greater than lower ({lower:g} ≥ {upper:g} {unit})")
    if upper - lower > span_max:
        raise t.error("upper", f"range {upper - lower:g} {unit} exceeds {span_word}")
    if upper - lower < MIN_RANGE:
        raise t.error("upper", f"range {upper - lower:.3g} {unit} is below {MIN_RANGE:g} {unit}")
    max_velocity = _rate(t, "max_velocity", VELOCITY_RANGE, rate_unit)
    max_acceleration = _rate(t, "max_acceleration", ACCELERATION_RANGE, f"{rate_unit}²", 4.0 * max_velocity)
    home = t.number("home", min(max(0.0, lower), upper))
    if not lower <= home <= upper:
        raise t.error("home", f"{home:.6g} {unit} is outside [{lower:g}, {upper:g}] {unit}")
    servo_table = t.table("servo")
    servo = _parse_servo(servo_table, prismatic) if servo_table is not None else None
    t.finish()
    values = (lower, upper, max_velocity, max_acceleration, home)
    if prismatic:  # mm → m
        lower_si, upper_si, v_si, acc_si, home_si = (x / 1000.0 for x in values)
    else:
        lower_si, upper_si, v_si, acc_si, home_si = map(math.radians, values)
    return Joint(
        name,
        a,
        math.radians(alpha),
        d,
        math.radians(offset),
        lower_si,
        upper_si,
        v_si,
        acc_si,
        home_si,
        servo,
        kind,
    )


def _parse_gripper(t: _Table) -> Gripper:
    name = t.identifier("name", "gripper")
    open_, closed = t.angle("open"), t.angle("closed")
    if open_ == closed:
        raise t.error("closed", "must differ from open")
    if abs(open_ - closed) < MIN_RANGE:
        raise t.error("closed", f"{abs(open_ - closed):.3g} deg from open is below {MIN_RANGE:g} deg")
    if abs(open_ - closed) > 720.0:
        raise t.error("closed", f"{abs(open_ - closed):g} deg from open exceeds two turns")
    max_velocity = _rate(t, "max_velocity", VELOCITY_RANGE, "deg/s", 90.0)
    servo_table = t.table("servo")
    servo = _parse_servo(servo_table) if servo_table is not None else None
    t.finish()
    return Gripper(name, math.radians(open_), math.radians(closed), math.radians(max_velocity), servo)


def _parse_transform(t: _Table | None) -> NDArray[np.float64]:
    if t is None:
        return np.eye(4)
    xyz, rpy = t.vector3("xyz", MAX_LENGTH, "m"), t.vector3("rpy", MAX_ANGLE, "deg")
    t.finish()
    return pose(xyz, np.radians(rpy))


def _parse_bus(t: _Table | None) -> Bus:
    if t is None:
        return Bus()
    port = t.string("port", "") or None
    baudrate = t.integer("baudrate", 1_000_000, lo=9600, hi=10_500_000)
    protocol = t.number("protocol", 2.0)
    if protocol != 2.0:
        raise t.error("protocol", f"only Dynamixel Protocol 2.0 is supported, got {protocol}")
    t.finish()
    return Bus(port, baudrate, protocol)


def parse_arm(data: dict[str, Any], path: str | Path = "<config>") -> Arm:
    """Validate parsed TOML ``data`` (from the file at ``path``, for messages) into an :class:`Arm`."""
    path = Path(path)
    top = _Table(data, path, "")
    name = top.identifier("name")
    description = top.string("description", "")
    source = top.string("source", "")
    convention = top.choice("dh", DHConvention)
    raw_joints = top.get("joints", required=True)
    if not isinstance(raw_joints, list) or not raw_joints:
        raise top.error("joints", "must be a non-empty array of tables ([[joints]])")
    if len(raw_joints) > MAX_JOINTS:
        raise top.error("joints", f"{len(raw_joints)} joints; at most {MAX_JOINTS}")
    joints = tuple(_parse_joint(_Table(j, path, f"joints[{i}]")) for i, j in enumerate(raw_joints))
    tool = _parse_transform(top.table("tool"))
    base = _parse_transform(top.table("base"))
    gripper_table = top.table("gripper")
    gripper = _parse_gripper(gripper_table) if gripper_table is not None else None
    bus = _parse_bus(top.table("bus"))
    # --- [workspace] (issue 12: table, base keep-out, boxes; armctl.model.workspace) ---------------------------
    workspace_table = top.table("workspace")
    workspace = parse_workspace(workspace_table) if workspace_table is not None else Workspace()
    # --- end [workspace] ---------------------------------------------------------------------------------------
    # --- [poses]: named joint poses (armctl.model.poses) ---
    poses = parse_poses(top.table("poses"), joints)
    # --- end [poses] ---
    top.finish()

    seen_names: dict[str, int] = {}
    for i, joint in enumerate(joints):
        if joint.name in seen_names:
            raise ConfigError(
                path,
                f"joints[{i}].name",
                f"duplicate joint name {joint.name!r} (also joints[{seen_names[joint.name]}])",
            )
        seen_names[joint.name] = i
    if gripper is not None and gripper.name in seen_names:
        raise ConfigError(path, "gripper.name", f"duplicate name {gripper.name!r} (also a joint)")

    seen_ids: dict[int, str] = {}
    owners = [(f"joints[{i}].servo", j.servo) for i, j in enumerate(joints)]
    owners.append(("gripper.servo", gripper.servo if gripper else None))
    for key, servo in owners:
        if servo is None:
            continue
        for field, servo_id in (("id", servo.id), ("secondary_id", servo.secondary_id)):
            if servo_id is None:
                continue
            if servo_id in seen_ids:
                raise ConfigError(path, f"{key}.{field}", f"duplicate servo id {servo_id} (also {seen_ids[servo_id]})")
            seen_ids[servo_id] = f"{key}.{field}"

    return Arm(
        name=name,
        convention=convention,
        joints=joints,
        tool=tool,
        base=base,
        gripper=gripper,
        bus=bus,
        description=description,
        source=source,
        path=path,
        workspace=workspace,
        poses=poses,
    )
