"""Calibration files: each servo's measured zero tick, one JSON file per physical arm, next to its config.

``armctl calibrate CONFIG --port P`` turns torque off, lets the user pose the arm at its zero pose (every joint at
q = 0, as the config's DH table defines it) and records each servo's Present Position as its ``zero_tick``.
The file ``<config dir>/<config stem>.calibration.json`` (or ``<stem>.<name>.calibration.json`` for a second arm of
the same kind, ``--name``) then overrides the config's ``zero_tick``/``secondary_zero_tick`` wherever it has an
entry. It also records each servo's model number and firmware: :meth:`Calibration.check` compares them (and the
ids and roles) with what connect() finds on the bus, so a file never silently applies to other servos.

Format (version 1)::

    {"format": "armctl-calibration", "version": 1, "arm": "wx250s", "recorded": "2025-01-31T12:00:00+00:00",
     "port": "/dev/ttyUSB0",
     "servos": [{"id": 2, "joint": "shoulder", "role": "primary", "model": "XM430-W350", "model_number": 1020,
                 "firmware": 48, "zero_tick": 2051}, ...]}

Malformed files raise :class:`~armctl.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from armctl.dynamixel.servo_map import Role, ServoMap
from armctl.errors import ConfigError, ParameterError
from armctl.files import MAX_CONFIG_BYTES, atomic_write, quoted, read_text
from armctl.model.arm_file import check_name

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "ServoRecord",
    "Calibration",
    "calibration_path",
    "load_calibration",
    "zero_offsets",
    "offset_problems",
    "FORMAT",
    "VERSION",
    "MAX_ZERO_OFFSET",
]

FORMAT, VERSION = "armctl-calibration", 1
SUFFIX = ".calibration.json"
#: The farthest (rad) a recorded zero may sit from the config's nominal zero tick before recording refuses it.
#: The nominal zero ticks are the vendors' assembly zeros (horns keyed to the shaft), so a built arm posed at its
#: zero pose reads within a few degrees of them: posing by eye errs by a few degrees, and that is what a
#: calibration corrects. 20 deg is several times that, yet far below what a slumped or mis-posed arm reads (the
#: issue's 55 and 113 deg), and 20 deg on a 0.25 m link already moves the tool by 87 mm: not a correction but the
#: wrong pose (or a horn mounted on the wrong spline tooth, which is a build fault to fix, not to calibrate away).
MAX_ZERO_OFFSET = math.radians(20.0)


@dataclass(frozen=True)
class ServoRecord:
    """One servo's calibration: its zero tick and the identity it had when recorded."""

    id: int
    joint: str
    role: str  # a Role value
    model: str
    model_number: int
    firmware: int
    zero_tick: int


@dataclass(frozen=True)
class Calibration:
    """Zero ticks of one physical arm (see the module docstring)."""

    arm: str
    servos: tuple[ServoRecord, ...]
    recorded: str = ""
    port: str = ""

    @property
    def zero_ticks(self) -> dict[int, int]:
        """``{servo id: zero tick}``: what overrides the config."""
        return {s.id: s.zero_tick for s in self.servos}

    @classmethod
    def record(
        cls,
        arm: Arm,
        servo_map: ServoMap,
        ticks: Mapping[int, int],
        identities: Mapping[int, tuple[int, int]],
        port: str = "",
    ) -> Calibration:
        """A calibration from the present ``ticks`` ({id: tick}, at the zero pose) of the servos named there, with
        their ``identities`` ({id: (model number, firmware)})."""
        records = []
        for c in servo_map.channels:
            if c.servo_id in ticks:
                number, firmware = identities[c.servo_id]
                records.append(
                    ServoRecord(
                        c.servo_id,
                        c.name,
                        c.role.value,
                        c.model.name,
                        int(number),
                        int(firmware),
                        int(ticks[c.servo_id]),
                    )
                )
        stamp = datetime.now(UTC).replace(microsecond=0).isoformat()
        return cls(arm.name, tuple(records), stamp, port)

    def check(
        self, arm: Arm, servo_map: ServoMap, found: Mapping[int, tuple[int, int]], path: str | Path = "calibration"
    ) -> list[str]:
        """Why this calibration does not belong to the arm on the bus (empty list: it does). ``found`` holds
        ``{id: (model number, firmware)}`` from Ping."""
        problems = []
        if self.arm != arm.name:
            problems.append(f"{path} was recorded for arm {self.arm!r}, the config is {arm.name!r}")
        for s in self.servos:
            if s.id not in servo_map:
                problems.append(f"{path} has servo {s.id} ({s.joint}), which the config does not")
                continue
            c = servo_map.channel(s.id)
            if (c.name, c.role.value) != (s.joint, s.role):
                problems.append(f"{path} has servo {s.id} as {s.joint}/{s.role}, the config as {c.name}/{c.role.value}")
            if s.id in found:
                number, firmware = found[s.id]
                if number != s.model_number:
                    problems.append(
                        f"{c.label}: model number {number} on the bus, {s.model_number} ({s.model}) when calibrated"
                    )
                if firmware != s.firmware:
                    problems.append(f"{c.label}: firmware {firmware} on the bus, {s.firmware} when calibrated")
        return problems

    # ----------------------------------------------------------------------------------------------- files

    def to_json(self) -> str:
        body = {
            "format": FORMAT,
            "version": VERSION,
            "arm": self.arm,
            "recorded": self.recorded,
            "port": self.port,
            "servos": [asdict(s) for s in self.servos],
        }
        return json.dumps(body, indent=2) + "\n"

    def save(self, path: str | Path) -> Path:
        """Write the file atomically (a uniquely named temporary file, fsync'ed, renamed over it; see
        :func:`armctl.files.atomic_write`). Any failure is a :class:`ConfigError` and leaves the old file."""
        path = Path(path)
        with atomic_write(path, lambda reason: ConfigError(path, None, reason)) as f:
            f.write(self.to_json())
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration file (a regular file of at most 1 MiB; a byte-order mark is fine)."""
        path = Path(path)
        text = read_text(path, lambda reason: ConfigError(path, None, reason), limit=MAX_CONFIG_BYTES)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(path, None, f"not JSON: {exc.msg} (line {exc.lineno})") from None
        except RecursionError:
            raise ConfigError(path, None, "nested too deeply") from None
        return cls.from_dict(data, path)

    @classmethod
    def from_dict(cls, data: Any, path: str | Path = "<calibration>") -> Calibration:
        if not isinstance(data, dict):
            raise ConfigError(path, None, "must be a JSON object")
        if data.get("format") != FORMAT:
            raise ConfigError(path, "format", f"must be {FORMAT!r}")
        if data.get("version") != VERSION:
            raise ConfigError(path, "version", f"unsupported version {data.get('version')!r} (expected {VERSION})")
        arm = _field(data, "arm", str, path, "")
        servos = data.get("servos")
        if not isinstance(servos, list):
            raise ConfigError(path, "servos", "must be a list")
        records, seen = [], set()
        roles = {r.value for r in Role}
        for k, s in enumerate(servos):
            key = f"servos[{k}]"
            if not isinstance(s, dict):
                raise ConfigError(path, key, "must be an object")
            record = ServoRecord(
                _field(s, "id", int, path, key),
                _field(s, "joint", str, path, key),
                _field(s, "role", str, path, key),
                _field(s, "model", str, path, key),
                _field(s, "model_number", int, path, key),
                _field(s, "firmware", int, path, key),
                _field(s, "zero_tick", int, path, key),
            )
            if record.role not in roles:
                raise ConfigError(path, f"{key}.role", f"unknown role {record.role!r}; valid: {sorted(roles)}")
            if record.id in seen:
                raise ConfigError(path, f"{key}.id", f"duplicate servo id {record.id}")
            seen.add(record.id)
            records.append(record)
        return cls(arm, tuple(records), str(data.get("recorded", "")), str(data.get("port", "")))


def zero_offsets(servo_map: ServoMap, zero_ticks: Mapping[int, int]) -> dict[int, float]:
    """``{servo id: offset}``: how far (rad, at the servo shaft) each recorded zero tick is from ``servo_map``'s
    own (the config's nominal) zero tick; servos not in ``zero_ticks`` are left out."""
    return {
        c.servo_id: (zero_ticks[c.servo_id] - c.zero_tick) * 2.0 * math.pi / c.model.ticks_per_rev
        for c in servo_map.channels
        if c.servo_id in zero_ticks
    }


def offset_problems(servo_map: ServoMap, zero_ticks: Mapping[int, int], limit: float = MAX_ZERO_OFFSET) -> list[str]:
    """Why the recorded ``zero_ticks`` ({id: tick}) do not look like the arm at its zero pose: each servo more
    than ``limit`` rad from ``servo_map``'s nominal zero tick (empty list: none is)."""
    problems = []
    for servo_id, offset in zero_offsets(servo_map, zero_ticks).items():
        if abs(offset) > limit:
            c = servo_map.channel(servo_id)
            problems.append(
                f"{c.label} reads {zero_ticks[servo_id]}, {math.degrees(offset):+.1f} deg from its nominal zero "
                f"tick {c.zero_tick} (more than {math.degrees(limit):g} deg)"
            )
    return problems


def _field(obj: dict[str, Any], name: str, kind: type, path: str | Path, key: str) -> Any:
    where = f"{key}.{name}" if key else name
    if name not in obj:
        raise ConfigError(path, where, "missing required key")
    value = obj[name]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ConfigError(path, where, f"must be {'an integer' if kind is int else 'a string'}")
    return value


def calibration_path(config_path: str | Path, name: str | None = None) -> Path:
    """Where the calibration of the arm described by ``config_path`` lives (``name`` tells apart several
    physical arms that share one config; an identifier, like an arm's name: it becomes part of a file name)."""
    config_path = Path(config_path)
    if name:
        why = check_name(name)
        if why is not None:
            raise ParameterError(f"calibration name {quoted(name)} {why}")
    middle = f".{name}" if name else ""
    return config_path.with_name(f"{config_path.stem}{middle}{SUFFIX}")


def load_calibration(arm: Arm, name: str | None = None) -> tuple[Calibration, Path] | None:
    """The calibration file next to ``arm``'s config, or None when there is none (or the arm has no file)."""
    if arm.path is None:
        return None
    path = calibration_path(arm.path, name)
    if not path.exists():
        return None
    return Calibration.load(path), path
