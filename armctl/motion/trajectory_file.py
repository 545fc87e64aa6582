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

An arm with a prismatic joint writes that joint's column in m and says so: ``# units: rad, m, s``; a file of an
arm without one is unchanged (``rad, s``). Reading requires the units line of the arm's kind (when there is one).

Reading validates the whole file before anything can move: a problem raises :class:`TrajectoryError` naming
the file, line and column. Samples a little beyond a limit (:data:`LIMIT_TOLERANCE`) are returned as read and
speeds are not judged here: :func:`armctl.motion.conditioning.condition` clamps, judges and re-times them, so
that a caller can say what it changed.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl._version import __version__
from armctl.errors import TrajectoryError
from armctl.files import atomic_write, check_output, open_new, open_regular, quoted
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
    "MAX_BYTES",
    "MAX_SAMPLES",
    "MAX_LINE",
    "MAX_GAP",
    "MAX_TIME",
]

# How far (rad) a sample may lie beyond a joint (or gripper) limit and still be read: 2.0 deg. Measured samples
# legitimately pass a limit: a limp arm (record, torque off) falls onto the twin's soft joint stop and bounces
# up to 1.09 deg past it (wx250s wrist_angle; 0.06 deg on the OpenMANIPULATOR-X), resting 0.47 deg past it under
# its own weight; a position loop stopping at a limit overshoots it (the gripper closing: 0.26-0.29 deg, twin and
# sim-bus); an encoder rounds to ±½ tick (0.044 deg at 4096 ticks/rev). The worst measured, 1.09 + 0.04 deg,
# with a margin for the impact's step phase on another host or a heavier arm: 2.0 deg (23 ticks), still a small
# fraction of any joint's travel. The reader returns such samples as they are; armctl.motion.conditioning clamps
# them into the limits and says so. Farther is refused with the file's line and column.
LIMIT_TOLERANCE = math.radians(2.0)  # a prismatic joint: 2 mm (``arm.per_radian``: 1 mm per degree)
_MAGIC = "armctl trajectory"


def units(arm: Arm) -> str:
    """The units line of ``arm``'s files: ``"rad, s"``, or ``"rad, m, s"`` with a prismatic joint (its column in m)."""
    return "rad, m, s" if arm.has_prismatic else "rad, s"


# ------------------------------------------------------------------------------------------------- writing


class TrajectoryWriter:
    """Writes a trajectory file one sample at a time, flushing every row, so an interrupted recording keeps
    every sample taken. Use as a context manager.

    The file is checked when the writer is made (an existing file that is not a regular file, or any existing
    file unless ``force``, is refused then) but opened only at the first sample: a motion refused before it
    starts leaves whatever was at ``path`` untouched. ``inputs``: files that ``path`` must not be (a replay's
    source). ``stream``: write into this open text file instead (the caller owns it; see
    :func:`write_trajectory`)."""

    def __init__(
        self,
        path: str | Path,
        arm: Arm,
        *,
        rate_hz: float | None = None,
        with_gripper: bool = False,
        force: bool = False,
        inputs: Sequence[str | Path] = (),
        stream: IO[str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.arm = arm
        gripper = arm.gripper if with_gripper else None
        self.with_gripper = gripper is not None
        self.force = force
        self.count = 0
        self._owned = stream is None
        if stream is None:
            check_output(self.path, self._error, force=force, inputs=inputs)
        self._file: IO[str] | None = stream
        header = [_MAGIC, f"arm: {arm.name}", f"joints: {', '.join(arm.joint_names)}"]
        if gripper is not None:
            header.append(f"gripper: {gripper.name}")
        header += [
            f"units: {units(arm)}",
            f"rate_hz: {rate_hz:g}" if rate_hz else "rate_hz: variable",
            f"armctl_version: {__version__}",
            f"created: {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}",
        ]
        columns = ["t", *arm.joint_names] + ([gripper.name] if gripper is not None else [])
        self._header = "".join(f"# {line}\n" for line in header) + ",".join(columns) + "\n"
        if stream is not None:
            stream.write(self._header)

    @property
    def opened(self) -> bool:
        """Whether the file exists yet (it is created at the first sample)."""
        return self._file is not None

    def _error(self, reason: str) -> TrajectoryError:
        return TrajectoryError(f"{self.path}: {reason}")

    def _open(self) -> IO[str]:
        f = open_new(self.path, self._error, force=self.force)
        self._file = f
        self._write(self._header)
        return f

    def _write(self, text: str) -> None:
        assert self._file is not None
        try:
            self._file.write(text)
            self._file.flush()
        except OSError as exc:
            raise self._error(f"cannot write: {exc.strerror or exc}") from None

    def write(self, t: float, q: ArrayLike, gripper: float | None = None) -> None:
        """Append one sample: time s, joints (n,) rad (m if prismatic), gripper angle rad (written when the file has the column)."""
        if self._file is None:
            self._open()
        values = [f"{t:.6f}"] + [repr(float(v)) for v in np.asarray(q, dtype=float)]
        if self.with_gripper:
            values.append(repr(float(gripper)) if gripper is not None else "nan")
        self._write(",".join(values) + "\n")
        self.count += 1

    def close(self) -> None:
        """Close the file (when this writer opened it), its rows made durable first."""
        f = self._file
        if f is None or not self._owned or f.closed:
            return
        try:
            f.flush()
            os.fsync(f.fileno())
        except OSError:
            pass  # every row was flushed as written; durability is best effort here
        finally:
            f.close()

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def count_samples(path: str | Path) -> int:
    """Sample rows in a trajectory file (comment lines and the column header excluded), without parsing them."""
    with open_regular(path, lambda reason: TrajectoryError(f"{path}: {reason}")) as f:
        return max(0, sum(1 for line in f if line.strip() and not line.lstrip().startswith(b"#")) - 1)


def write_trajectory(
    path: str | Path, arm: Arm, trajectory: Trajectory, rate_hz: float | None = None, *, force: bool = True
) -> Path:
    """Write a whole trajectory to ``path`` atomically (see :func:`armctl.files.atomic_write`): a failure never
    leaves a partial file, and an existing ``path`` stays as it was. ``force``: replace an existing file."""
    path = Path(path)
    with atomic_write(path, lambda reason: TrajectoryError(f"{path}: {reason}"), force=force) as f:
        writer = TrajectoryWriter(path, arm, rate_hz=rate_hz, with_gripper=trajectory.gripper is not None, stream=f)
        for i, (t, q) in enumerate(zip(trajectory.t, trajectory.q)):
            writer.write(t, q, None if trajectory.gripper is None else trajectory.gripper[i])
    return path


def _rate_hz(trajectory: Trajectory) -> float | None:
    if len(trajectory) < 2:
        return None
    steps = np.diff(trajectory.t)
    median = float(np.median(steps))
    return round(1.0 / median, 6) if np.allclose(steps, median, rtol=1e-3, atol=1e-6) else None


def write_trajectory_atomic(path: str | Path, arm: Arm, trajectory: Trajectory, *, force: bool = True) -> Path:
    """:func:`write_trajectory` with the ``rate_hz`` header recovered from the sample spacing."""
    return write_trajectory(path, arm, trajectory, rate_hz=_rate_hz(trajectory), force=force)


# ------------------------------------------------------------------------------------------------- reading

MAX_BYTES = 1 << 30  # 1 GiB: the largest trajectory file read (about 40 M samples of a 6-joint arm as written)
MAX_SAMPLES = 10_000_000  # samples in one file: 28 h at 100 Hz, 0.6 GB of float64 for a 6-joint arm
MAX_LINE = 1 << 16  # bytes in one line
MAX_GAP = 10.0  # s between two samples; a longer one is refused unless the caller allows it
MAX_TIME = 1e7  # s, |t|: float64 still resolves 2 ns there, so a step of a control tick stays exact


def read_trajectory(
    path: str | Path, arm: Arm, *, max_gap: float | None = MAX_GAP, limit_tolerance: float = LIMIT_TOLERANCE
) -> Trajectory:
    """Read and validate a trajectory file for ``arm``: header, joint names, numbers, monotonic time, joint
    limits (a sample more than ``limit_tolerance`` rad beyond one is refused; ``math.inf`` to read any, as a
    plot does). (Speeds are checked by :func:`~armctl.motion.trajectory.check_limits`, so a caller can offer to
    re-time instead.)

    Bounded: a regular file of at most :data:`MAX_BYTES`, :data:`MAX_SAMPLES` rows and :data:`MAX_LINE` bytes a
    line; times within ±:data:`MAX_TIME` s; no gap between samples above ``max_gap`` s (None: any). The rows are
    parsed one at a time into one preallocated array, so memory stays at the size of the result."""
    path = Path(path)
    with open_regular(path, lambda reason: TrajectoryError(f"{path}: {reason}")) as f:
        size = os.fstat(f.fileno()).st_size
        if size > MAX_BYTES:
            raise TrajectoryError(f"{path}: too large ({size} bytes; the limit is {MAX_BYTES})")
        lines = _Lines(f, path)
        meta, header = _header(lines)
        if header is None:
            if not lines.nonblank:
                raise TrajectoryError(f"{path}: empty file")
            raise TrajectoryError(f"{path}: no column header (expected 't,{','.join(arm.joint_names)}')")
        _check_meta(path, meta, arm)
        header_line, header_text = header
        columns, with_gripper = _columns(path, header_text, header_line, arm)
        data, line_numbers = _rows(path, lines, header_line, columns, size)
    t = data[:, 0]
    _check_times(path, t, line_numbers, max_gap)
    q = _check_positions(path, arm, data[:, 1 : 1 + arm.n], line_numbers, limit_tolerance)
    gripper = (
        _check_gripper(path, arm, data[:, -1], line_numbers, len(columns), limit_tolerance) if with_gripper else None
    )
    return Trajectory(t, q, gripper)


class _Lines:
    """The lines of an open trajectory file as (line number, raw bytes), each at most :data:`MAX_LINE` bytes and
    free of NUL bytes; ``complete`` says whether the last line read ended with a newline. Text is decoded (and
    checked to be UTF-8) by :meth:`text`, so data rows can be parsed as bytes."""

    def __init__(self, f: IO[bytes], path: Path) -> None:
        self.f, self.path = f, path
        self.count = 0  # lines read
        self.offset = 0  # bytes read
        self.nonblank = False
        self.complete = True

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> tuple[int, bytes]:
        raw = self.f.readline(MAX_LINE + 1)
        if not raw:
            raise StopIteration
        self.count += 1
        if len(raw) > MAX_LINE:
            raise _error(self.path, self.count, f"line longer than {MAX_LINE} bytes")
        nul = raw.find(b"\x00")
        if nul >= 0:
            raise TrajectoryError(f"{self.path}: not a text file (NUL byte at offset {self.offset + nul})")
        start = self.offset
        self.offset += len(raw)
        self.complete = raw.endswith(b"\n")
        if self.count == 1 and raw.startswith(_BOM):
            raw = raw[len(_BOM) :]
            start += len(_BOM)
        self._start = start
        return self.count, raw

    def text(self, raw: bytes) -> str:
        """The last line read, as text."""
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise TrajectoryError(f"{self.path}: not UTF-8 text (byte {self._start + exc.start})") from None


_BOM = "\ufeff".encode()


def _error(path: Path, line: int, message: str, column: int | None = None, hint: str | None = None) -> TrajectoryError:
    """An error at ``line`` (1-based) and optionally ``column`` (1-based) of the file ``path``."""
    where = f"{path}:{line}" + (f":{column}" if column is not None else "")
    return TrajectoryError(f"{where}: {message}", hint=hint)


def _header(lines: _Lines) -> tuple[dict[str, str], tuple[int, str] | None]:
    """The ``# key: value`` comments before the column header (keys lower-case), and the column header's line
    number and text (None: the file has none)."""
    meta: dict[str, str] = {}
    for number, raw in lines:
        stripped = lines.text(raw).strip()
        if stripped:
            lines.nonblank = True
        if stripped.startswith("#"):
            key, _, value = stripped.lstrip("#").strip().partition(":")
            if value:
                meta[key.strip().lower()] = value.strip()
            continue
        if stripped:
            return meta, (number, stripped)
    return meta, None


def _check_meta(path: Path, meta: dict[str, str], arm: Arm) -> None:
    """Refuse a file in other units or recorded on another arm (when its header says so)."""
    expected = units(arm)
    if "units" in meta and meta["units"].replace(" ", "") != expected.replace(" ", ""):
        raise _error(path, 1, f"units are {quoted(meta['units'])}; {arm.name}'s trajectory files are in {expected!r}")
    if "arm" in meta and meta["arm"] != arm.name:
        raise _error(path, 1, f"recorded on arm {quoted(meta['arm'])}, not {arm.name!r}")


def _columns(path: Path, header: str, header_line: int, arm: Arm) -> tuple[list[str], bool]:
    """The column names in ``header`` (line ``header_line``) — ``t``, the arm's joints in order, optionally its
    gripper — and whether the gripper column is there."""
    columns = [c.strip() for c in header.split(",")]
    expected = ["t", *arm.joint_names]
    gripper_name = arm.gripper.name if arm.gripper is not None else None
    with_gripper = len(columns) == len(expected) + 1 and gripper_name is not None and columns[-1] == gripper_name
    if columns[: len(expected)] != expected or len(columns) not in (len(expected), len(expected) + with_gripper):
        raise _error(
            path,
            header_line,
            f"columns are {quoted(','.join(columns))}; expected {','.join(expected)!r}"
            + (f" (optionally ,{gripper_name})" if gripper_name else ""),
        )
    return columns, with_gripper


def _rows(
    path: Path, lines: _Lines, header_line: int, columns: list[str], size: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The samples after the header as an array (N, columns), every value a finite number, and the line number
    of each row. Parsed row by row into one array sized for the most rows ``size`` bytes can hold (its untouched
    pages cost no memory), trimmed in place at the end."""
    width = len(columns)
    capacity = min(MAX_SAMPLES, size // (2 * width) + 1)  # a row is at least "0," per column
    data = np.empty((capacity, width))
    line_numbers = np.empty(capacity, dtype=np.int64)
    n = 0
    for number, raw in lines:
        line = raw.strip()
        if not line or line.startswith(b"#"):
            continue
        fields = line.split(b",")
        if len(fields) != width:
            truncated = not lines.complete  # only the last line can lack its newline
            message = f"{len(fields)} values, expected {width}" + (" (truncated last line?)" if truncated else "")
            raise _error(path, number, message)
        if n == MAX_SAMPLES:
            raise _error(path, number, f"more than {MAX_SAMPLES} samples")
        try:
            data[n] = list(map(float, fields))
        except ValueError:
            lines.text(raw)  # a non-UTF-8 line says so
            for column, field in enumerate(fields, 1):
                _number(path, number, column, field, columns)
            raise  # unreachable: some field did not parse
        line_numbers[n] = number
        n += 1
    if n == 0:
        raise _error(path, header_line, "no samples after the header")
    data.resize((n, width), refcheck=False)
    line_numbers.resize(n, refcheck=False)
    if not np.isfinite(data).all():
        i, j = map(int, np.argwhere(~np.isfinite(data))[0])
        raise _error(path, int(line_numbers[i]), f"{data[i, j]} is not finite ({columns[j]})", j + 1)
    return data, line_numbers


def _number(path: Path, line: int, column: int, field: bytes, columns: list[str]) -> float:
    """The number in ``field`` at ``line``, ``column`` (1-based, of ``columns``)."""
    try:
        return float(field)
    except ValueError:
        text = quoted(field.strip().decode("utf-8", errors="replace"))
        raise _error(path, line, f"{text} is not a number ({columns[column - 1]})", column) from None


def _check_times(path: Path, t: NDArray[np.float64], line_numbers: NDArray[np.int64], max_gap: float | None) -> None:
    """Refuse times beyond ±:data:`MAX_TIME`, times that do not strictly increase, and (unless ``max_gap`` is
    None) a step longer than ``max_gap`` s, naming the lines."""
    far = np.abs(t) > MAX_TIME
    if np.any(far):
        i = int(np.flatnonzero(far)[0])
        raise _error(path, int(line_numbers[i]), f"time {t[i]:.6g} s is beyond ±{MAX_TIME:g} s", 1)
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        kind = "repeats" if steps[i - 1] == 0 else "goes backwards from"
        raise _error(
            path, int(line_numbers[i]), f"time {t[i]:g} s {kind} {t[i - 1]:g} s (line {line_numbers[i - 1]})", 1
        )
    if max_gap is not None and len(steps) and steps.max() > max_gap:
        i = int(np.argmax(steps)) + 1
        raise _error(
            path,
            int(line_numbers[i]),
            f"{steps[i - 1]:.6g} s since the previous sample (line {line_numbers[i - 1]}) is above {max_gap:g} s",
            1,
            hint="allow long gaps explicitly if the arm is meant to hold that long",
        )


def _check_positions(
    path: Path, arm: Arm, q: NDArray[np.float64], line_numbers: NDArray[np.int64], tolerance: float = LIMIT_TOLERANCE
) -> NDArray[np.float64]:
    """The joints (N, n) rad (m if prismatic) as read, each within ``tolerance`` (:data:`LIMIT_TOLERANCE`; a
    prismatic joint ``tolerance · arm.per_radian`` m) of its limits (not clamped:
    :func:`armctl.motion.conditioning.condition` clamps and reports it); a joint beyond a limit by more is
    refused, naming its line and column."""
    slack = tolerance * arm.per_radian if arm.has_prismatic else tolerance
    below, above = q < arm.lower - slack, q > arm.upper + slack
    if np.any(below | above):
        i, j = map(int, np.argwhere(below | above)[0])
        limit = arm.lower[j] if below[i, j] else arm.upper[j]
        joint = arm.joints[j]
        show = joint.to_display
        raise _error(
            path,
            int(line_numbers[i]),
            f"{joint.name} = {q[i, j] * show:.2f} {joint.unit} is beyond its "
            f"{'lower' if below[i, j] else 'upper'} limit {limit * show:.2f} {joint.unit}",
            j + 2,
        )
    return q


def _check_gripper(
    path: Path,
    arm: Arm,
    gripper: NDArray[np.float64],
    line_numbers: NDArray[np.int64],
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
            int(line_numbers[i]),
            f"gripper = {math.degrees(gripper[i]):.2f} deg is outside "
            f"[{math.degrees(g.lower):.2f}, {math.degrees(g.upper):.2f}] deg",
            column,
        )
    return gripper
