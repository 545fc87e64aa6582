"""armctl.files: only regular files are read, within a size limit; outputs are regular files, replaced atomically."""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

import pytest

from armctl.errors import TrajectoryError
from armctl.files import atomic_write, check_output, open_new, read_bytes, read_text, shorten


def _error(path: Path) -> Callable[[str], TrajectoryError]:
    """The error a caller builds from the reason."""
    return lambda reason: TrajectoryError(f"{path}: {reason}")


@pytest.mark.parametrize(
    "content,refuse_nul,reason",
    [
        (None, False, "no such file"),
        (b"t,a\n\xff\xfe", False, "not UTF-8 text (byte 4)"),
        (b"t,a\n\x00\xff", True, "not a text file (NUL byte at offset 4)"),
        (b"t,a\n\x00\xff", False, "not UTF-8 text (byte 5)"),  # a format whose parser reports NULs itself
        (b"x" * 101, False, "too large (101 bytes; the limit is 100)"),
    ],
)
def test_read_text_says_why_a_file_is_not_text_in_the_callers_error(
    tmp_path: Path, content: bytes | None, refuse_nul: bool, reason: str
) -> None:
    path = tmp_path / "f.csv"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(TrajectoryError) as info:
        read_text(path, _error(path), refuse_nul=refuse_nul, limit=100)
    assert str(info.value) == f"{path}: {reason}"


def test_read_text_returns_the_text_without_a_byte_order_mark(tmp_path: Path) -> None:
    path = tmp_path / "ok.txt"
    path.write_bytes("\ufeffhéllo\n".encode())
    assert read_text(path, _error(path), refuse_nul=True) == "héllo\n"
    (tmp_path / "link.txt").symlink_to(path)
    assert read_text(tmp_path / "link.txt", _error(path)) == "héllo\n"


def test_special_files_are_refused_before_reading(tmp_path: Path) -> None:
    fifo = tmp_path / "f.toml"
    os.mkfifo(fifo)  # no writer: a blocking open would hang here
    for path, kind in ((fifo, "a FIFO"), (tmp_path, "a directory"), (Path("/dev/zero"), "a character device")):
        with pytest.raises(TrajectoryError, match=rf"not a regular file \({kind}\)"):
            read_bytes(path, _error(path))
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    with pytest.raises(TrajectoryError, match="not a regular file"):
        read_bytes(link, _error(link))


def test_shorten_bounds_quoted_input() -> None:
    assert shorten("abc") == "abc"
    assert shorten("x" * 81) == "x" * 80 + "…"
    assert shorten("x" * 10, limit=4) == "xxxx…"


def test_atomic_write_replaces_a_regular_file_keeping_its_mode(tmp_path: Path) -> None:
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    path.chmod(0o640)
    with atomic_write(path, _error(path)) as f:
        f.write("new\n")
    assert path.read_text() == "new\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]  # no temporary file left


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path: Path) -> None:
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_write(path, _error(path)) as f:
        f.write("half")
        raise RuntimeError("writer failed")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_atomic_write_writes_through_a_symlink_to_a_regular_file(tmp_path: Path) -> None:
    target = tmp_path / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with atomic_write(link, _error(link)) as f:
        f.write("new\n")
    assert link.is_symlink() and target.read_text() == "new\n"


def test_outputs_that_are_not_regular_files_are_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    to_dir = tmp_path / "to_dir"
    to_dir.symlink_to(tmp_path)
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere" / "x")
    for path in (fifo, tmp_path, to_dir, Path("/dev/null")):
        with pytest.raises(TrajectoryError, match="not a regular file"):
            check_output(path, _error(path))
        with pytest.raises(TrajectoryError, match="not a regular file"), atomic_write(path, _error(path)) as f:
            f.write("x")
        with pytest.raises(TrajectoryError, match="not a regular file"):
            open_new(path, _error(path), force=True)
    with pytest.raises(TrajectoryError, match="dangling"):
        check_output(dangling, _error(dangling))
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and to_dir.is_symlink()
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_open_new_keeps_an_existing_file_unless_forced_and_refuses_an_input(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("precious\n")
    with pytest.raises(TrajectoryError, match="already exists"):
        open_new(path, _error(path))
    assert path.read_text() == "precious\n"
    with pytest.raises(TrajectoryError, match="is also an input"):
        check_output(tmp_path / "." / "rec.csv", _error(path), inputs=[path])
    with open_new(path, _error(path), force=True) as f:
        f.write("new\n")
    assert path.read_text() == "new\n"
    with open_new(tmp_path / "fresh.csv", _error(path)) as f:
        f.write("x\n")
    assert (tmp_path / "fresh.csv").read_text() == "x\n"


def test_a_name_with_a_nul_byte_is_an_error_not_a_crash(tmp_path: Path) -> None:
    bad = tmp_path / "a\x00b"
    with pytest.raises(TrajectoryError, match="not a valid file name"):
        read_bytes(bad, _error(bad))
    with pytest.raises(TrajectoryError, match="not a valid file name"):
        check_output(bad, _error(bad))
