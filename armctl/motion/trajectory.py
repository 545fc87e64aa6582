"""Trajectories: time-stamped joint positions, their CSV files, validation against an arm, and re-timing.

File format (CSV, one row per sample, a comment header; loads in any spreadsheet or ``pandas.read_csv(f,
comment="#")``)::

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
the file, line and column.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl._version import __version__
from armctl.errors import TrajectoryError

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Trajectory",
    "TrajectoryWriter",
    "read_trajectory",
    "write_trajectory",
    "check_limits",
    "retime",
    "limit_usage",
    "retime_factor",
    "write_trajectory_atomic",
    "ACCEL_WINDOW",
    "LIMIT_TOLERANCE",
]

# A recorded sample this far (rad) beyond a limit — about 3 encoder ticks, a servo or the twin pressing on its
# limit — is clamped to the limit; farther is refused.
LIMIT_TOLERANCE = math.radians(0.25)
# Accelerations in a file are judged over this window (s): recorded servo positions carry encoder-tick noise
# that second differences at 100 Hz would turn into spurious accelerations.
ACCEL_WINDOW = 0.05
_MAGIC = "armctl trajectory"


@dataclass(frozen=True)
class Trajectory:
    """Samples at times ``t`` (N,) s, strictly increasing, of joints ``q`` (N, n) rad and optionally the
    gripper servo angle ``gripper`` (N,) rad."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    gripper: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        t, q = np.asarray(self.t, dtype=float), np.asarray(self.q, dtype=float)
        if t.ndim != 1 or q.ndim != 2 or len(t) != len(q) or len(t) == 0:
            raise ValueError(f"trajectory needs t (N,) and q (N, n) with N ≥ 1, got {t.shape} and {q.shape}")
        if np.any(np.diff(t) <= 0):
            raise ValueError("trajectory times must be strictly increasing")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        if self.gripper is not None:
            object.__setattr__(self, "gripper", np.asarray(self.gripper, dtype=float).reshape(len(t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)

    def sample(self, t: float) -> tuple[NDArray[np.float64], float | None]:
        """Joints (n,) and gripper at time ``t`` s by linear interpolation (held at the ends)."""
        if t <= self.t[0]:
            i, f = 0, 0.0
        elif t >= self.t[-1]:
            i, f = len(self.t) - 1, 0.0
        else:
            i = int(np.searchsorted(self.t, t, side="right")) - 1
            f = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        if f == 0.0:
            q = self.q[i].copy()
            g = None if self.gripper is None else float(self.gripper[i])
        else:
            q = self.q[i] + f * (self.q[i + 1] - self.q[i])
            g = None if self.gripper is None else float(self.gripper[i] + f * (self.gripper[i + 1] - self.gripper[i]))
        return q, g

    def shifted(self, dt: float) -> Trajectory:
        """The same samples, ``dt`` s later."""
        return Trajectory(self.t + dt, self.q, self.gripper)

    def scaled(self, factor: float) -> Trajectory:
        """Played ``factor`` times slower (> 1) or faster (< 1), starting at the same time."""
        return Trajectory(self.t[0] + (self.t - self.t[0]) * factor, self.q, self.gripper)

    def velocities(self) -> NDArray[np.float64]:
        """Finite-difference joint speeds between samples, (N - 1, n) rad/s."""
        return np.diff(self.q, axis=0) / np.diff(self.t)[:, None]

    def accelerations(self, window: float = ACCEL_WINDOW) -> NDArray[np.float64]:
        """Joint accelerations (M, n) rad/s² from velocities averaged over ``window`` s (see ``ACCEL_WINDOW``)."""
        if len(self.t) < 3:
            return np.zeros((0, self.q.shape[1]))
        dt = float(np.median(np.diff(self.t)))
        k = max(1, int(round(window / dt)))
        if len(self.t) <= 2 * k:
            k = max(1, (len(self.t) - 1) // 2)
        v = (self.q[k:] - self.q[:-k]) / (self.t[k:] - self.t[:-k])[:, None]  # velocity over k samples
        tv = 0.5 * (self.t[k:] + self.t[:-k])
        return (v[k:] - v[:-k]) / (tv[k:] - tv[:-k])[:, None]


# ------------------------------------------------------------------------------------------------- writing


class TrajectoryWriter:
    """Writes a trajectory file one sample at a time, flushing every row, so an interrupted recording keeps
    every sample taken. Use as a context manager."""

    def __init__(self, path: str | Path, arm: Arm, *, rate_hz: float | None = None, with_gripper: bool = False) -> None:

        self.path = Path(path)
        self.arm = arm
        self.with_gripper = with_gripper and arm.gripper is not None
        self.count = 0
        try:
            self._file: IO[str] = open(self.path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115 (open while recording; close() ends it)
        except OSError as exc:
            raise TrajectoryError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        header = [_MAGIC, f"arm: {arm.name}", f"joints: {', '.join(arm.joint_names)}"]
        if self.with_gripper:
            header.append(f"gripper: {arm.gripper.name}")  # type: ignore[union-attr]
        header += [
            "units: rad, s",
            f"rate_hz: {rate_hz:g}" if rate_hz else "rate_hz: variable",
            f"armctl_version: {__version__}",
            f"created: {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}",
        ]
        columns = ["t", *arm.joint_names] + ([arm.gripper.name] if self.with_gripper else [])  # type: ignore[union-attr]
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


def read_trajectory(path: str | Path, arm: Arm) -> Trajectory:
    """Read and validate a trajectory file for ``arm``: header, joint names, numbers, monotonic time, joint
    limits. (Speeds are checked by :func:`check_limits`, so a caller can offer to re-time instead.)"""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TrajectoryError(f"{path}: no such file") from None
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if b"\x00" in raw:
        offset = raw.index(b"\x00")
        raise TrajectoryError(f"{path}: not a text file (NUL byte at offset {offset})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{path}: not UTF-8 text (byte {exc.start})") from None

    def error(line: int, message: str, column: int | None = None) -> TrajectoryError:
        where = f"{path}:{line}" + (f":{column}" if column is not None else "")
        return TrajectoryError(f"{where}: {message}")

    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise TrajectoryError(f"{path}: empty file")
    meta: dict[str, str] = {}
    header_line = None
    for number, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped.startswith("#"):
            key, _, value = stripped.lstrip("#").strip().partition(":")
            if value:
                meta[key.strip().lower()] = value.strip()
            continue
        if stripped:
            header_line = number
            break
    if header_line is None:
        raise TrajectoryError(f"{path}: no column header (expected 't,{','.join(arm.joint_names)}')")
    if "units" in meta and meta["units"].replace(" ", "") != "rad,s":
        raise error(1, f"units are {meta['units']!r}; armctl trajectory files are in 'rad, s'")
    if "arm" in meta and meta["arm"] != arm.name:
        raise error(1, f"recorded on arm {meta['arm']!r}, not {arm.name!r}")

    columns = [c.strip() for c in lines[header_line - 1].split(",")]
    expected = ["t", *arm.joint_names]
    gripper_name = arm.gripper.name if arm.gripper is not None else None
    with_gripper = len(columns) == len(expected) + 1 and gripper_name is not None and columns[-1] == gripper_name
    if columns[: len(expected)] != expected or len(columns) not in (len(expected), len(expected) + with_gripper):
        raise error(
            header_line,
            f"columns are {','.join(columns)!r}; expected {','.join(expected)!r}"
            + (f" (optionally ,{gripper_name})" if gripper_name else ""),
        )
    width = len(columns)
    rows: list[list[float]] = []
    line_numbers: list[int] = []
    for number in range(header_line + 1, len(lines) + 1):
        line = lines[number - 1].strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        if len(fields) != width:
            last = number == len(lines) and not text.endswith("\n")
            raise error(number, f"{len(fields)} values, expected {width}" + (" (truncated last line?)" if last else ""))
        row = []
        for column, field in enumerate(fields, 1):
            try:
                value = float(field)
            except ValueError:
                raise error(number, f"{field.strip()!r} is not a number ({columns[column - 1]})", column) from None
            if not math.isfinite(value):
                raise error(number, f"{field.strip()} is not finite ({columns[column - 1]})", column)
            row.append(value)
        rows.append(row)
        line_numbers.append(number)
    if not rows:
        raise error(header_line, "no samples after the header")
    data = np.array(rows)
    t = data[:, 0]
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        kind = "repeats" if steps[i - 1] == 0 else "goes backwards from"
        raise error(line_numbers[i], f"time {t[i]:g} s {kind} {t[i - 1]:g} s (line {line_numbers[i - 1]})", 1)
    q = data[:, 1 : 1 + arm.n]
    below, above = q < arm.lower - LIMIT_TOLERANCE, q > arm.upper + LIMIT_TOLERANCE
    if np.any(below | above):
        i, j = map(int, np.argwhere(below | above)[0])
        limit = arm.lower[j] if below[i, j] else arm.upper[j]
        raise error(
            line_numbers[i],
            f"{arm.joint_names[j]} = {math.degrees(q[i, j]):.2f} deg is beyond its "
            f"{'lower' if below[i, j] else 'upper'} limit {math.degrees(limit):.2f} deg",
            j + 2,
        )
    q = np.clip(q, arm.lower, arm.upper)
    gripper = None
    if with_gripper:
        gripper = data[:, -1]
        g = arm.gripper
        assert g is not None
        bad = (gripper < g.lower - LIMIT_TOLERANCE) | (gripper > g.upper + LIMIT_TOLERANCE)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise error(
                line_numbers[i],
                f"gripper = {math.degrees(gripper[i]):.2f} deg is outside "
                f"[{math.degrees(g.lower):.2f}, {math.degrees(g.upper):.2f}] deg",
                width,
            )
        gripper = np.clip(gripper, g.lower, g.upper)
    return Trajectory(t, q, gripper)


def check_limits(arm: Arm, trajectory: Trajectory, *, source: str = "trajectory", speed: float = 1.0) -> None:
    """Raise :class:`TrajectoryError` if, played ``speed`` times as fast, any joint speed or acceleration exceeds
    the arm's limits (naming the joint, the time and the factor :func:`retime` would slow it by)."""
    factor = retime_factor(arm, trajectory.scaled(1.0 / speed))
    if factor <= 1.0:
        return
    v = np.abs(trajectory.velocities()) * speed / arm.max_velocity
    a = np.abs(trajectory.accelerations()) * speed**2 / arm.max_acceleration
    if v.size and v.max() >= (a.max() if a.size else 0.0) ** 0.5:
        i, j = np.unravel_index(int(np.argmax(v)), v.shape)
        what = (
            f"{arm.joint_names[j]} moves at {math.degrees(v[i, j] * arm.max_velocity[j]):.1f} deg/s "
            f"(limit {math.degrees(arm.max_velocity[j]):.1f}) at t = {trajectory.t[i]:.3f} s"
        )
    else:
        i, j = np.unravel_index(int(np.argmax(a)), a.shape)
        what = (
            f"{arm.joint_names[j]} accelerates at {math.degrees(a[i, j] * arm.max_acceleration[j]):.0f} deg/s² "
            f"(limit {math.degrees(arm.max_acceleration[j]):.0f})"
        )
    raise TrajectoryError(f"{source}: too fast: {what}; --retime would slow it {factor:.2f}×")


def limit_usage(arm: Arm, trajectory: Trajectory) -> float:
    """The time scale at which ``trajectory`` would just touch a speed or acceleration limit: the largest of
    |velocity| / limit and √(|acceleration| / limit) over every sample and joint (0 for a still trajectory;
    above 1: too fast; 0.5: it could play twice as fast)."""
    v = np.abs(trajectory.velocities()) / arm.max_velocity
    a = np.abs(trajectory.accelerations()) / arm.max_acceleration
    return float(max(v.max() if v.size else 0.0, math.sqrt(a.max()) if a.size else 0.0))


def retime_factor(arm: Arm, trajectory: Trajectory) -> float:
    """How many times slower ``trajectory`` must play to respect every speed and acceleration limit (≥ 1)."""
    return max(1.0, limit_usage(arm, trajectory))


def retime(arm: Arm, trajectory: Trajectory, margin: float = 1.02) -> Trajectory:
    """The same path, uniformly slowed just enough (times a small ``margin``) to respect the limits.

    Slowing stretches the sample spacing, which changes how many samples the acceleration window spans, so
    the factor is re-measured until the slowed path passes.
    """
    for _ in range(20):
        factor = retime_factor(arm, trajectory)
        if factor <= 1.0:
            return trajectory
        trajectory = trajectory.scaled(factor * margin)
    raise TrajectoryError("could not re-time the trajectory within the limits")
