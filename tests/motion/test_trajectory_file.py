"""Trajectory files: round trip, live and atomic writing, and every kind of bad file refused with file, line and
column before anything can move."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from armctl import TrajectoryError
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import (
    LIMIT_TOLERANCE,
    TrajectoryWriter,
    count_samples,
    read_trajectory,
    write_trajectory,
    write_trajectory_atomic,
)
from tests.helpers import load

ARM = load("wx250s")
NAMES = ",".join(ARM.joint_names)


def _good_rows(n: int = 50, dt: float = 0.01) -> list[str]:
    t = np.arange(n) * dt
    q = 0.2 * np.sin(np.outer(t, np.arange(1, ARM.n + 1)))
    return [",".join([f"{ti:.6f}"] + [repr(float(v)) for v in row]) for ti, row in zip(t, q)]


def _file(tmp_path: Path, rows: list[str], header: str | None = None, name: str = "t.csv") -> Path:
    path = tmp_path / name
    lines = ["# armctl trajectory", f"# arm: {ARM.name}", "# units: rad, s", header or f"t,{NAMES}"] + rows
    path.write_text("\n".join(lines) + "\n")
    return path


def test_write_then_read_round_trip_with_gripper(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(40) * 0.01
    q = np.clip(ARM.home + 0.01 * np.cumsum(rng.normal(size=(40, ARM.n)), axis=0), ARM.lower, ARM.upper)
    g = np.linspace(ARM.gripper.closed, ARM.gripper.open, 40)
    path = tmp_path / "rec.csv"
    write_trajectory(path, ARM, Trajectory(t, q, g), rate_hz=100)
    text = path.read_text()
    assert "# arm: wx250s" in text and "# units: rad, s" in text and "# rate_hz: 100" in text
    assert f"t,{NAMES},gripper" in text
    back = read_trajectory(path, ARM)
    assert back.t == pytest.approx(t, abs=1e-6) and np.array_equal(back.q, q) and np.array_equal(back.gripper, g)


def test_writer_flushes_every_row(tmp_path: Path) -> None:
    path = tmp_path / "live.csv"
    with TrajectoryWriter(path, ARM, rate_hz=100) as writer:
        for k in range(3):
            writer.write(k * 0.01, ARM.home)
            assert len(read_trajectory(path, ARM)) == k + 1  # readable while still being written


def _bad_cases() -> list[tuple[str, object, str]]:
    good = _good_rows()
    above = good[:10] + [good[10].rsplit(",", 1)[0] + ",4.0"] + good[11:]
    return [
        ("empty", b"", "empty"),
        ("header_only", [], "no samples"),
        ("comments_only", b"# armctl trajectory\n# arm: wx250s\n", "no column header"),
        ("wrong_joint_names", ("rows", good, "t," + NAMES.replace("elbow", "knee")), "columns"),
        ("wrong_column_count", good[:5] + [good[5] + ",0.1"] + good[6:], "expected"),
        (
            "text_in_a_number",
            good[:3] + [good[3].replace(",", ",abc,", 1).replace(",abc,", ",abc", 1)] + good[4:],
            "not a number",
        ),
        ("nan", good[:7] + [good[7].rsplit(",", 1)[0] + ",nan"] + good[8:], "not finite"),
        ("time_backwards", good[:9] + ["0.001000" + good[9][8:]] + good[10:], "backwards"),
        (
            "duplicate_time",
            good[:9] + [good[8].split(",", 1)[0] + "," + good[9].split(",", 1)[1]] + good[10:],
            "repeats",
        ),
        ("beyond_limits", above, "beyond"),
        ("truncated_last_line", ("raw", good[:-1] + [good[-1][: len(good[-1]) // 2]]), "truncated"),
        ("binary_junk", bytes(range(256)) * 4, "not a text file"),
        ("other_arm", ("arm", good), "recorded on arm"),
        ("degrees", ("units", good), "units"),
        ("not_utf8", b"t,\xff\xfe\n", "UTF-8"),
    ]


@pytest.mark.parametrize("kind,content,word", _bad_cases(), ids=[c[0] for c in _bad_cases()])
def test_bad_trajectory_files_are_refused(tmp_path: Path, kind: str, content: object, word: str) -> None:
    path = tmp_path / f"{kind}.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, list):
        path = _file(tmp_path, content, name=path.name)
    else:
        mode, rows, *rest = content  # type: ignore[misc]
        if mode == "rows":
            path = _file(tmp_path, rows, header=rest[0], name=path.name)
        elif mode == "raw":  # no newline after the cut-off last line
            path.write_text("\n".join([f"t,{NAMES}"] + rows))
        elif mode == "arm":
            path.write_text("# arm: some_other_arm\n" + "\n".join([f"t,{NAMES}"] + rows) + "\n")
        elif mode == "units":
            path.write_text("# units: deg, s\n" + "\n".join([f"t,{NAMES}"] + rows) + "\n")
    with pytest.raises(TrajectoryError) as info:
        read_trajectory(path, ARM)
    message = str(info.value)
    assert str(path) in message and word.lower() in message.lower(), message
    assert "\n" not in message


def test_errors_name_line_and_column(tmp_path: Path) -> None:
    good = _good_rows()
    bad = good[:3] + [good[3].rsplit(",", 1)[0] + ",oops"] + good[4:]
    path = _file(tmp_path, bad)
    with pytest.raises(TrajectoryError, match=rf"{path.name}:8:{ARM.n + 1}: 'oops' is not a number \(wrist_rotate\)"):
        read_trajectory(path, ARM)


def test_at_least_twelve_kinds_of_bad_file() -> None:
    assert len(_bad_cases()) >= 12


def test_a_sample_a_hair_beyond_a_limit_is_read_as_is_and_one_farther_is_refused(tmp_path: Path) -> None:
    rows = _good_rows(5)
    limit = float(ARM.upper[0])

    def beyond(by: float) -> str:
        return f"0.020000,{limit + by!r}" + ",0.0" * (ARM.n - 1)

    near = _file(tmp_path, rows[:2] + [beyond(0.5 * LIMIT_TOLERANCE)], name="near.csv")
    assert read_trajectory(near, ARM).q[2, 0] == limit + 0.5 * LIMIT_TOLERANCE  # clamped by motion.conditioning
    far = _file(tmp_path, rows[:2] + [beyond(2.0 * LIMIT_TOLERANCE)], name="far.csv")
    with pytest.raises(TrajectoryError, match=r"far.csv:7:2: waist = .* deg is beyond its upper limit"):
        read_trajectory(far, ARM)


def test_count_samples_counts_rows_without_parsing(tmp_path: Path) -> None:
    path = _file(tmp_path, _good_rows(7) + ["# a comment between rows", "", "not, even, numbers"])
    assert count_samples(path) == 8
    assert count_samples(_file(tmp_path, [], name="none.csv")) == 0


def test_atomic_writing_replaces_the_file_only_when_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "out.csv"
    path.write_text("the old file\n")
    t = np.arange(30) * 0.01
    trajectory = Trajectory(t, np.tile(ARM.home, (30, 1)))
    assert write_trajectory_atomic(path, ARM, trajectory) == path
    assert "# rate_hz: 100" in path.read_text()  # the rate, recovered from the sample spacing
    assert len(read_trajectory(path, ARM)) == 30
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    path.write_text("the old file\n")
    write_row = TrajectoryWriter.write

    def disk_full_after_ten_rows(self: TrajectoryWriter, *args: object) -> None:
        if self.count == 10:
            raise OSError(28, "No space left on device")
        write_row(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(TrajectoryWriter, "write", disk_full_after_ten_rows)
    with pytest.raises(TrajectoryError, match="out.csv: cannot write: No space left on device"):
        write_trajectory_atomic(path, ARM, trajectory)
    assert path.read_text() == "the old file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]  # no temporary file left behind


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
