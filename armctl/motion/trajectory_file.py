"""Trajectory files: the CSV format, reading with validation against an arm, and writing (live or atomic).

One row per sample under a comment header; loads in any spreadsheet or ``pandas.read_csv(f, comment="#")``::

    # armctl trajectory
    # arm: wx250s
    # joints: waist, shoulder, elbow, forearm_roll, wrist_angle, wrist_rotate
    # gripper: gripper
    # units: rad, s
    # rate_hz: 100
    # armctl_version: 0.1.0
    # created: 2026-12-12T15:00:00+00:00
    t,waist,shoulder,elbow,forearm_roll,wrist_angle,wrist_rotate,gripper
    0.000000,0.0,...

Reading validates the whole file before anything can move: a problem raises :class:`TrajectoryError` naming
the file, line and column. Samples a little beyond a limit (:data:`LIMIT_TOLERANCE`) are returned as read and
speeds are not judged here: :func:`armctl.motion.conditioning.condition` clamps, judges and re-times them, so
that a caller can say what it changed.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl._version import __version__
from armctl.errors import TrajectoryError
from armctl.model.toml_table import read_text
from armctl.motion.trajectory import Trajectory

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "TrajectoryWriter",
    "read_trajectory",
    "write_trajectory",
    "write_trajectory_atomic",
    "count_samples",
    "LIMIT_TOLERANCE",
]

# How far (rad) a sample may lie beyond a joint (or gripper) limit and still be read: 2.0 deg. Measured samples
# legitimately pass a limit: a limp arm (record, torque off) falls onto the twin's soft joint stop and bounces
# up to 1.09 deg past it (wx250s wrist_angle; 0.06 deg on the OpenMANIPULATOR-X), resting 0.47 deg past it under
# its own weight; a position loop stopping at a limit overshoots it (the gripper closing: 0.26-0.29 deg, twin and
# sim-bus); an encoder rounds to ±½ tick (0.044 deg at 4096 ticks/rev). The worst measured, 1.09 + 0.04 deg,
# with a margin for the impact's step phase on another host or a heavier arm: 2.0 deg (23 ticks), still a small
# fraction of any joint's travel. The reader returns such samples as they are; armctl.motion.conditioning clamps
# them into the limits and says so. Farther is refused with the file's line and column.
LIMIT_TOLERANCE = math.radians(2.0)
_MAGIC = "armctl trajectory"


# ------------------------------------------------------------------------------------------------- writing


class TrajectoryWriter:
    """Writes a trajectory file one sample at a time, flushing every row, so an interrupted recording keeps
    every sample taken. Use as a context manager."""

    def __init__(self, path: str | Path, arm: Arm, *, rate_hz: float | None = None, with_gripper: bool = False) -> None:
        self.path = Path(path)
        self.arm = arm
        gripper = arm.gripper if with_gripper else None
        self.with_gripper = gripper is not None
        self.count = 0
        try:
            self._file: IO[str] = open(self.path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115 (open while recording; close() ends it)
        except OSError as exc:
            raise TrajectoryError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        header = [_MAGIC, f"arm: {arm.name}", f"joints: {', '.join(arm.joint_names)}"]
        if gripper is not None:
            header.append(f"gripper: {gripper.name}")
        header += [
            "units: rad, s",
            f"rate_hz: {rate_hz:g}" if rate_hz else "rate_hz: variable",
            f"armctl_version: {__version__}",
            f"created: {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}",
        ]
        columns = ["t", *arm.joint_names] + ([gripper.name] if gripper is not None else [])
        self._file.write("".join(f"# {line}\n" for line in header) + ",".join(columns) + "\n")
        self._file.flush()

    def write(self, t: float, q: ArrayLike, gripper: float | None = None) -> None:
        """Append one sample: time s, joints (n,) rad, gripper angle rad (written when the file has the column)."""
        values = [f"{t:.6f}"] + [repr(float(v)) for v in np.asarray(q, dtype=float)]
        if self.with_gripper:
            values.append(repr(float(gripper)) if gripper is not None else "nan")
        self._file.write(",".join(values) + "\n")
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def count_samples(path: str | Path) -> int:
    """Sample rows in a trajectory file (comment lines and the column header excluded), without parsing them."""
    with open(path, encoding="utf-8", errors="replace") as f:
        return max(0, sum(1 for line in f if line.strip() and not line.lstrip().startswith("#")) - 1)


def write_trajectory(path: str | Path, arm: Arm, trajectory: Trajectory, rate_hz: float | None = None) -> None:
    """Write a whole trajectory to ``path``."""
    with TrajectoryWriter(path, arm, rate_hz=rate_hz, with_gripper=trajectory.gripper is not None) as writer:
        for i, (t, q) in enumerate(zip(trajectory.t, trajectory.q)):
            writer.write(t, q, None if trajectory.gripper is None else trajectory.gripper[i])


def _rate_hz(trajectory: Trajectory) -> float | None:
    if len(trajectory) < 2:
        return None
    steps = np.diff(trajectory.t)
    median = float(np.median(steps))
    return round(1.0 / median, 6) if np.allclose(steps, median, rtol=1e-3, atol=1e-6) else None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_trajectory_atomic(path: str | Path, arm: Arm, trajectory: Trajectory) -> Path:
    """Write ``trajectory`` to ``path`` through a temporary file in the same directory, renamed over ``path``
    once complete: a failure never leaves a partial file, and an existing ``path`` stays as it was."""
    import tempfile  # here, not at the top: it pulls in shutil, random and the compressors, which `import armctl` need not

    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        write_trajectory(tmp, arm, trajectory, rate_hz=_rate_hz(trajectory))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; give it the permissions open() would
        os.replace(tmp, path)
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# ------------------------------------------------------------------------------------------------- reading


def read_trajectory(path: str | Path, arm: Arm, *, limit_tolerance: float = LIMIT_TOLERANCE) -> Trajectory:
    """Read and validate a trajectory file for ``arm``: header, joint names, numbers, monotonic time, joint
    limits (a sample more than ``limit_tolerance`` rad beyond one is refused; ``math.inf`` to read any, as a
    plot does). (Speeds are checked by :func:`~armctl.motion.trajectory.check_limits`, so a caller can offer to
    re-time instead.)"""
    path = Path(path)
    text = read_text(path, lambda reason: TrajectoryError(f"{path}: {reason}"), refuse_nul=True)
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise TrajectoryError(f"{path}: empty file")
    meta, header_line = _header(lines)
    if header_line is None:
        raise TrajectoryError(f"{path}: no column header (expected 't,{','.join(arm.joint_names)}')")
    _check_meta(path, meta, arm)
    columns, with_gripper = _columns(path, lines, header_line, arm)
    data, line_numbers = _rows(path, lines, header_line, columns, complete=text.endswith("\n"))
    t = data[:, 0]
    _check_times(path, t, line_numbers)
    q = _check_positions(path, arm, data[:, 1 : 1 + arm.n], line_numbers, limit_tolerance)
    gripper = (
        _check_gripper(path, arm, data[:, -1], line_numbers, len(columns), limit_tolerance) if with_gripper else None
    )
    return Trajectory(t, q, gripper)


def _error(path: Path, line: int, message: str, column: int | None = None) -> TrajectoryError:
    """An error at ``line`` (1-based) and optionally ``column`` (1-based) of the file ``path``."""
    where = f"{path}:{line}" + (f":{column}" if column is not None else "")
    return TrajectoryError(f"{where}: {message}")


def _header(lines: list[str]) -> tuple[dict[str, str], int | None]:
    """The ``# key: value`` comments before the column header (keys lower-case), and the column header's line
    number (None: the file has none)."""
    meta: dict[str, str] = {}
    for number, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped.startswith("#"):
            key, _, value = stripped.lstrip("#").strip().partition(":")
            if value:
                meta[key.strip().lower()] = value.strip()
            continue
        if stripped:
            return meta, number
    return meta, None


def _check_meta(path: Path, meta: dict[str, str], arm: Arm) -> None:
    """Refuse a file in other units or recorded on another arm (when its header says so)."""
    if "units" in meta and meta["units"].replace(" ", "") != "rad,s":
        raise _error(path, 1, f"units are {meta['units']!r}; armctl trajectory files are in 'rad, s'")
    if "arm" in meta and meta["arm"] != arm.name:
        raise _error(path, 1, f"recorded on arm {meta['arm']!r}, not {arm.name!r}")


def _columns(path: Path, lines: list[str], header_line: int, arm: Arm) -> tuple[list[str], bool]:
    """The column names at ``header_line`` — ``t``, the arm's joints in order, optionally its gripper — and
    whether the gripper column is there."""
    columns = [c.strip() for c in lines[header_line - 1].split(",")]
    expected = ["t", *arm.joint_names]
    gripper_name = arm.gripper.name if arm.gripper is not None else None
    with_gripper = len(columns) == len(expected) + 1 and gripper_name is not None and columns[-1] == gripper_name
    if columns[: len(expected)] != expected or len(columns) not in (len(expected), len(expected) + with_gripper):
        raise _error(
            path,
            header_line,
            f"columns are {','.join(columns)!r}; expected {','.join(expected)!r}"
            + (f" (optionally ,{gripper_name})" if gripper_name else ""),
        )
    return columns, with_gripper


def _rows(
    path: Path, lines: list[str], header_line: int, columns: list[str], *, complete: bool
) -> tuple[NDArray[np.float64], list[int]]:
    """The samples after the header as an array (N, columns), every value a finite number, and the line number
    of each row. ``complete``: the text ends with a newline (else a short last row was probably cut off)."""
    width = len(columns)
    rows: list[list[float]] = []
    line_numbers: list[int] = []
    for number in range(header_line + 1, len(lines) + 1):
        line = lines[number - 1].strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        if len(fields) != width:
            truncated = number == len(lines) and not complete
            message = f"{len(fields)} values, expected {width}" + (" (truncated last line?)" if truncated else "")
            raise _error(path, number, message)
        rows.append([_number(path, number, column, field, columns) for column, field in enumerate(fields, 1)])
        line_numbers.append(number)
    if not rows:
        raise _error(path, header_line, "no samples after the header")
    return np.array(rows), line_numbers


def _number(path: Path, line: int, column: int, field: str, columns: list[str]) -> float:
    """The finite number in ``field`` at ``line``, ``column`` (1-based, of ``columns``)."""
    try:
        value = float(field)
    except ValueError:
        raise _error(path, line, f"{field.strip()!r} is not a number ({columns[column - 1]})", column) from None
    if not math.isfinite(value):
        raise _error(path, line, f"{field.strip()} is not finite ({columns[column - 1]})", column)
    return value


def _check_times(path: Path, t: NDArray[np.float64], line_numbers: list[int]) -> None:
    """Refuse times that do not strictly increase, naming the two lines."""
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        kind = "repeats" if steps[i - 1] == 0 else "goes backwards from"
        raise _error(path, line_numbers[i], f"time {t[i]:g} s {kind} {t[i - 1]:g} s (line {line_numbers[i - 1]})", 1)


def _check_positions(
    path: Path, arm: Arm, q: NDArray[np.float64], line_numbers: list[int], tolerance: float = LIMIT_TOLERANCE
) -> NDArray[np.float64]:
    """The joints (N, n) rad as read, each within ``tolerance`` (:data:`LIMIT_TOLERANCE`) of its limits (not clamped:
    :func:`armctl.motion.conditioning.condition` clamps and reports it); a joint beyond a limit by more is
    refused, naming its line and column."""
    below, above = q < arm.lower - tolerance, q > arm.upper + tolerance
    if np.any(below | above):
        i, j = map(int, np.argwhere(below | above)[0])
        limit = arm.lower[j] if below[i, j] else arm.upper[j]
        raise _error(
            path,
            line_numbers[i],
            f"{arm.joint_names[j]} = {math.degrees(q[i, j]):.2f} deg is beyond its "
            f"{'lower' if below[i, j] else 'upper'} limit {math.degrees(limit):.2f} deg",
            j + 2,
        )
    return q


def _check_gripper(
    path: Path,
    arm: Arm,
    gripper: NDArray[np.float64],
    line_numbers: list[int],
    column: int,
    tolerance: float = LIMIT_TOLERANCE,
) -> NDArray[np.float64]:
    """The gripper angles (N,) rad as read, within ``tolerance`` of its range (not clamped, like the
    joints); one outside it by more is refused, naming its line and ``column``."""
    g = arm.gripper
    assert g is not None
    bad = (gripper < g.lower - tolerance) | (gripper > g.upper + tolerance)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise _error(
            path,
            line_numbers[i],
            f"gripper = {math.degrees(gripper[i]):.2f} deg is outside "
            f"[{math.degrees(g.lower):.2f}, {math.degrees(g.upper):.2f}] deg",
            column,
        )
    return gripper
