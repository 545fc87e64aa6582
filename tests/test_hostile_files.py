"""A corpus of hostile files, generated here, through the installed CLI: each ends in one clean line with exit 2
(or the job's own refusal), never a traceback or a hang, and nothing is written outside the test's folder.

The per-format details (every key, bound and message) are the format modules' tests; this is the end-to-end
promise for the cases of the reliability report (reviews/reliability-2026-12.md #3, #4, #8–#12, #14, #18, #19).
"""

from __future__ import annotations

import os
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import MAX_LINE, read_trajectory, write_trajectory
from tests.helpers import ROOT, assert_clean_error, config, load, run_armctl

PLANAR = (ROOT / "hardware_configs" / "planar_2link.toml").read_text()
TIMEOUT = 60.0  # s per command: a hang fails the test instead of the suite


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return run_armctl(*args, cwd=cwd, timeout=TIMEOUT)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file under ``folder`` but the virtualenv and caches (never walked into: the
    virtualenv alone holds some 20 000 files)."""
    out = {}
    for top, dirs, files in os.walk(folder):
        skip = {"__pycache__", ".pytest_cache"} | ({".venv", ".git"} if Path(top) == folder else set())
        dirs[:] = [d for d in dirs if d not in skip]
        for name in (f for f in files if f not in skip):  # (.git is a file in a worktree)
            path = Path(top, name)
            if path.is_file() and not path.is_symlink():
                st = path.stat()
                out[str(path)] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture
def confined(tmp_path: Path):
    """The test's folder (also the commands' working folder); afterwards the repository is unchanged and the
    report's escape targets do not exist."""
    before = _snapshot(ROOT)
    yield tmp_path
    assert _snapshot(ROOT) == before, "a command wrote into the repository"
    assert not Path("/tmp/armctl_pwned").exists()


def _planar(tmp_path: Path, old: str, new: str, name: str = "hostile.toml") -> str:
    assert old in PLANAR, old
    path = tmp_path / name
    path.write_text(PLANAR.replace(old, new, 1))
    return str(path)


# ------------------------------------------------------------------------------------------ descriptions


@pytest.mark.parametrize(
    "old,new,words",
    [
        ('name = "planar_2link"', 'name = "/tmp/armctl_pwned/evil"', ("name:", "must be a letter")),
        ('name = "planar_2link"', 'name = "../../armctl_pwned2"', ("name:", "must be")),
        ('name = "shoulder"', 'name = "j\\"/><bad x=\\""', ("joints[0].name:",)),
        ('name = "shoulder"', 'name = "nul\\u0000"', ()),
        ('name = "shoulder"', 'name = "shoul,der"', ("joints[0].name:",)),
        ('name = "planar_2link"', 'name = "planar "', ("name:",)),
    ],
)
def test_hostile_names_are_refused_by_every_command_that_loads_them(
    confined: Path, old: str, new: str, words: tuple[str, ...]
) -> None:
    cfg = _planar(confined, old, new)
    for command in (("info", cfg), ("twin", "export", cfg, "--sim-root", str(confined / "sim"))):
        assert_clean_error(run(*command, cwd=confined), 2, *words)
    assert not (confined / "sim").exists()


def test_absurd_numbers_and_deep_nesting_are_one_line_not_a_traceback(confined: Path) -> None:
    cases = [
        (_planar(confined, "a = 1.0", "a = 1e200", "a.toml"), "joints[0].a: must be in [-10, 10] m"),
        (_planar(confined, "max_velocity = 90.0", "max_velocity = 1e-300", "v.toml"), "max_velocity"),
    ]
    deep = confined / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    cases.append((str(deep), "nested deeper than"))
    for cfg, words in cases:
        assert_clean_error(run("info", cfg, cwd=confined), 2, words)


def test_special_files_are_refused_without_reading_or_hanging(confined: Path) -> None:
    fifo = confined / "f.toml"
    os.mkfifo(fifo)
    for target in (str(fifo), "/dev/zero", str(confined)):
        assert_clean_error(run("info", target, cwd=confined), 2, "not a regular file")
    assert_clean_error(run("replay", config("wx250s"), str(fifo), cwd=confined), 2, "not a regular file")
    assert_clean_error(run("replay", config("wx250s"), "/dev/zero", cwd=confined), 2, "not a regular file")


# ------------------------------------------------------------------------------------------ trajectories


def _trajectory(path: Path, n: int = 30) -> Path:
    arm = load("wx250s")
    t = np.arange(n) * 0.01
    q = arm.home + 0.01 * np.sin(np.outer(t, np.ones(arm.n)))
    write_trajectory(path, arm, Trajectory(t, q), rate_hz=100)
    return path


def test_hostile_trajectories_are_refused_before_anything_moves(confined: Path) -> None:
    good = _trajectory(confined / "good.csv").read_text().splitlines()
    header_at = next(i for i, line in enumerate(good) if line.startswith("t,"))
    gap = confined / "gap.csv"
    last = good[-1].split(",")
    gap.write_text("\n".join([*good, ",".join(["1000000.0", *last[1:]])]) + "\n")
    long_header = confined / "long_header.csv"
    long_header.write_text(
        "\n".join([*good[:header_at], good[header_at] + "x" * (MAX_LINE + 1), *good[header_at + 1 :]])
    )
    long_field = confined / "long_field.csv"
    long_field.write_text("\n".join([*good[:-1], good[-1] + "x" * 5000]) + "\n")
    huge_time = confined / "huge_time.csv"
    huge_time.write_text("\n".join([*good, ",".join(["1e300", *last[1:]])]) + "\n")
    for path, words in (
        (gap, "is above 10 s"),
        (long_header, "line longer than"),
        (long_field, "…' is not a number"),
        (huge_time, "is beyond"),
    ):
        result = run("replay", config("wx250s"), str(path), cwd=confined)
        assert_clean_error(result, 2, str(path), words)
        assert len(result.stderr) < 400, result.stderr


# ------------------------------------------------------------------------------------------ outputs


def test_a_refused_jog_leaves_an_existing_recording_untouched(confined: Path) -> None:
    precious = _trajectory(confined / "precious.csv")
    before = precious.read_bytes()
    jog = ("jog", config("wx250s"), "--to", "5", "5", "5", "--record", str(precious))
    assert_clean_error(run(*jog, cwd=confined), 2, "precious.csv", "already exists")
    assert_clean_error(run(*jog, "--force", cwd=confined), 1, "not reachable")
    assert precious.read_bytes() == before  # --force replaces it only from the first sample on


def test_replay_cannot_record_over_its_own_input(confined: Path) -> None:
    source = _trajectory(confined / "j.csv")
    before = source.read_bytes()
    for extra in ((), ("--force",)):
        result = run("replay", config("wx250s"), str(source), "--record", str(source), *extra, cwd=confined)
        assert_clean_error(result, 2, "is also an input")
    alias = confined / "alias.csv"
    alias.symlink_to(source)
    result = run("replay", config("wx250s"), str(source), "--record", str(alias), "--force", cwd=confined)
    assert_clean_error(result, 2, "is also an input")
    assert source.read_bytes() == before


def test_record_keeps_an_existing_file_unless_forced(confined: Path) -> None:
    out = _trajectory(confined / "rec.csv")
    before = out.read_bytes()
    record = ("record", config("wx250s"), "--out", str(out), "--duration", "0.05", "--torque", "on")
    assert_clean_error(run(*record, cwd=confined), 2, "rec.csv: already exists")
    assert out.read_bytes() == before
    result = run(*record, "--force", cwd=confined)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() != before and "recorded" in result.stdout


def test_an_output_that_is_not_a_regular_file_is_refused_and_kept(confined: Path) -> None:
    source = _trajectory(confined / "j.csv")
    fifo = confined / "null"
    os.mkfifo(fifo)
    to_dir = confined / "to_dir.csv"
    to_dir.symlink_to(confined)
    warp = ("warp", config("wx250s"), str(source), "--sample", "10", "--by", "0", "0", "0.005", "--retime")
    for target in (fifo, to_dir):
        assert_clean_error(run(*warp, "-o", str(target), cwd=confined), 2, "not a regular file")
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and to_dir.is_symlink()
    assert sorted(p.name for p in confined.iterdir()) == ["j.csv", "null", "to_dir.csv"]  # no temporary left


def test_every_file_armctl_writes_reads_back(confined: Path) -> None:
    source = _trajectory(confined / "j.csv")
    warped = confined / "warped.csv"
    warp = ("warp", config("wx250s"), str(source), "--sample", "10", "--by", "0", "0", "0.005", "--retime")
    assert run(*warp, "-o", str(warped), cwd=confined).returncode == 0
    recorded = confined / "replayed.csv"
    result = run("replay", config("wx250s"), str(warped), "--record", str(recorded), cwd=confined)
    assert result.returncode == 0, result.stderr
    for path in (warped, recorded):
        assert len(read_trajectory(path, load("wx250s"))) > 0
    sim = confined / "sim"
    assert run("twin", "export", config("wx250s"), "--sim-root", str(sim), cwd=confined).returncode == 0
    assert run("twin", "export", config("wx250s"), "--sim-root", str(sim), cwd=confined).returncode == 0  # again
    assert sorted(p.name for p in (sim / "wx250s").iterdir()) == ["scene.xml", "wx250s.xml"]
