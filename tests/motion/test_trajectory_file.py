"""Trajectory files: round trip, live and atomic writing, and every kind of bad file refused with file, line and
column before anything can move."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from armctl import TrajectoryError
from armctl.motion import trajectory_file
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import (
    LIMIT_TOLERANCE,
    MAX_GAP,
    MAX_LINE,
    MAX_TIME,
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


# --------------------------------------------------------------------------------------- bounded reading


def test_a_byte_order_mark_and_crlf_lines_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "excel.csv"
    text = "\n".join(["# armctl trajectory", f"# arm: {ARM.name}", f"t,{NAMES}", *_good_rows(5)]) + "\n"
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    assert len(read_trajectory(path, ARM)) == 5


def test_a_gap_above_the_limit_is_refused_unless_allowed(tmp_path: Path) -> None:
    rows = _good_rows(3) + [f"1000000.0{','.join([''] + ['0.0'] * ARM.n)}"]
    path = _file(tmp_path, rows)
    with pytest.raises(
        TrajectoryError, match=rf"t.csv:8:1: 1e\+06 s since the previous sample \(line 7\) is above {MAX_GAP:g} s"
    ):
        read_trajectory(path, ARM)
    assert read_trajectory(path, ARM, max_gap=None).t[-1] == 1e6


@pytest.mark.parametrize("t", ["1e300", "1e16", "-2e7"])
def test_times_beyond_float_resolution_of_a_tick_are_refused(tmp_path: Path, t: str) -> None:
    row = f"{t}" + ",0.0" * ARM.n
    path = _file(tmp_path, [row, f"{float(t) + 0.01!r}" + ",0.0" * ARM.n] if t.startswith("-") else [row])
    with pytest.raises(TrajectoryError, match=rf"t.csv:5:1: time .* s is beyond ±{re.escape(f'{MAX_TIME:g}')} s"):
        read_trajectory(path, ARM, max_gap=None)


@pytest.mark.parametrize("where", ["header", "field"])
def test_a_huge_line_is_refused_and_the_message_stays_short(tmp_path: Path, where: str) -> None:
    path = tmp_path / "long.csv"
    long = "x" * (MAX_LINE + 10)
    header = f"t,{NAMES}" + (long if where == "header" else "")
    rows = _good_rows(3)
    if where == "field":
        rows[1] = rows[1].rsplit(",", 1)[0] + "," + long
    path.write_text("\n".join([header, *rows]) + "\n")
    with pytest.raises(TrajectoryError) as info:
        read_trajectory(path, ARM)
    assert f"line longer than {MAX_LINE} bytes" in str(info.value) and len(str(info.value)) < 200


def test_quoted_input_in_messages_is_cut_to_80_characters(tmp_path: Path) -> None:
    junk = "y" * 500
    rows = _good_rows(3)
    rows[1] = rows[1].rsplit(",", 1)[0] + "," + junk
    with pytest.raises(TrajectoryError) as info:
        read_trajectory(_file(tmp_path, rows), ARM)
    assert "'" + "y" * 80 + "…'" in str(info.value) and len(str(info.value)) < 200
    header = f"t,{NAMES}," + junk
    with pytest.raises(TrajectoryError, match="columns are .*…'; expected") as info:
        read_trajectory(_file(tmp_path, _good_rows(3), header=header, name="h.csv"), ARM)
    assert len(str(info.value)) < 300
    other = tmp_path / "other.csv"
    other.write_text(f"# arm: {junk}\nt,{NAMES}\n" + "\n".join(_good_rows(2)) + "\n")
    with pytest.raises(TrajectoryError, match="recorded on arm .*…', not 'wx250s'"):
        read_trajectory(other, ARM)


def test_special_files_are_refused_before_reading(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    for path in (fifo, tmp_path, Path("/dev/zero")):
        with pytest.raises(TrajectoryError, match="not a regular file"):
            read_trajectory(path, ARM)


def test_reading_keeps_memory_at_the_size_of_the_result(tmp_path: Path) -> None:
    """40 k rows (1.2 MB of text): the arrays are sized from the file and trimmed in place, so the peak of
    allocations (traced at their full size, pages touched or not) stays under 2.5× the result (1.9× here; the
    old list of lists of floats took ~25×)."""
    import tracemalloc

    n = 40_000
    path = tmp_path / "big.csv"
    with path.open("w") as f:
        f.write(f"# arm: {ARM.name}\nt,{NAMES}\n")
        f.writelines(f"{i * 0.01:.2f},0.1,0,0.2,0,0,0\n" for i in range(n))
    tracemalloc.start()
    try:
        trajectory = read_trajectory(path, ARM)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    result = trajectory.q.nbytes + trajectory.t.nbytes
    assert len(trajectory) == n and trajectory.t[-1] == pytest.approx((n - 1) * 0.01)
    assert peak < 2.5 * result, f"peak {peak / 1e6:.1f} MB for a {result / 1e6:.1f} MB result"


def test_more_samples_than_the_cap_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(trajectory_file, "MAX_SAMPLES", 10)
    with pytest.raises(TrajectoryError, match="t.csv:15: more than 10 samples"):
        read_trajectory(_file(tmp_path, _good_rows(11)), ARM)
    assert len(read_trajectory(_file(tmp_path, _good_rows(10), name="ten.csv"), ARM)) == 10


# ------------------------------------------------------------------------------------------ safe writing


def test_a_recording_is_created_at_its_first_sample_and_an_existing_one_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    with TrajectoryWriter(path, ARM, rate_hz=100) as writer:
        assert not path.exists() and not writer.opened
    assert not path.exists()  # nothing recorded, nothing created
    path.write_text("precious\n")
    with pytest.raises(TrajectoryError, match="rec.csv: already exists"):
        TrajectoryWriter(path, ARM)
    with TrajectoryWriter(path, ARM, force=True) as writer:
        assert path.read_text() == "precious\n"  # kept until the first sample
        writer.write(0.0, ARM.home)
    assert len(read_trajectory(path, ARM)) == 1


def test_a_recording_cannot_be_its_own_input_or_a_special_file(tmp_path: Path) -> None:
    source = _file(tmp_path, _good_rows(3))
    with pytest.raises(TrajectoryError, match="is also an input"):
        TrajectoryWriter(source, ARM, force=True, inputs=[str(source)])
    with pytest.raises(TrajectoryError, match="not a regular file"):
        TrajectoryWriter(Path("/dev/null"), ARM, force=True)


def test_atomic_writing_refuses_a_device_and_writes_through_a_symlink(tmp_path: Path) -> None:
    trajectory = Trajectory(np.arange(5) * 0.01, np.tile(ARM.home, (5, 1)))
    fifo = tmp_path / "null"
    os.mkfifo(fifo)
    with pytest.raises(TrajectoryError, match="null: not a regular file"):
        write_trajectory_atomic(fifo, ARM, trajectory)
    target = _file(tmp_path, _good_rows(3), name="target.csv")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_trajectory_atomic(link, ARM, trajectory)
    assert link.is_symlink() and len(read_trajectory(target, ARM)) == 5
