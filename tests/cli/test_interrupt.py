"""Ctrl-C (SIGINT) in the middle of each long job: exit 130, exactly one stderr line ``armctl CMD: interrupted``,
no traceback, and the job's own promise kept (the arm at rest, every recorded sample in a valid file, no partial
output file) — except ``record``, whose normal end is Ctrl-C: exit 0 and a summary.

Each job is signalled only once it is known to be running — its recording has rows, its first stdout line is out,
the teleop readout is on the screen — and every wait polls with a generous timeout (never a fixed sleep), so a
loaded machine makes the tests slower, not flaky. The jobs run long enough by construction (a 60 s move or file
on the wall clock; a 100 000-sample warp), not by racing a fast command.
"""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from tests.helpers import ROOT, Tmux, command_line, config, data_rows, load, readline, readout_idle_at, wait_until

TIMEOUT = 120.0  # s: for any one wait, on a loaded machine


@pytest.fixture
def start() -> Iterator[Callable[..., subprocess.Popen[str]]]:
    """Factory: ``process = start(*args)`` runs ``armctl ARGS...`` with stdout and stderr piped; killed afterwards
    if a test left it running."""
    started: list[subprocess.Popen[str]] = []

    def factory(*args: str) -> subprocess.Popen[str]:
        process = subprocess.Popen(
            [*command_line(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
        )
        started.append(process)
        return process

    yield factory
    for process in started:
        if process.poll() is None:
            process.kill()
            process.communicate()


def interrupt(process: subprocess.Popen[str], command: str) -> str:
    """Send SIGINT; check exit 130, one stderr line ``armctl COMMAND: interrupted`` and no traceback; the stdout."""
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    assert "Traceback" not in stderr, stderr
    assert process.returncode == 130, (process.returncode, stderr)
    assert [line for line in stderr.splitlines() if line.strip()] == [f"armctl {command}: interrupted"], stderr
    return stdout


def long_trajectory(path: Path, samples: int, rate_hz: float = 100.0) -> Trajectory:
    """A gentle wx250s trajectory of ``samples`` samples (a 20 s sine on four joints about a pose clear of the
    wrist singularity), within every limit, written to ``path``."""
    arm = load("wx250s")
    t = np.arange(samples) / rate_hz
    centre = np.radians([20.0, -10.0, 15.0, 10.0, 20.0, 5.0])
    q = centre + np.outer(np.sin(2 * np.pi * t / 20.0), np.radians([20.0, 10.0, -10.0, 0.0, 10.0, 0.0]))
    trajectory = Trajectory(t, q)
    write_trajectory(path, arm, trajectory, rate_hz=rate_hz)
    return trajectory


def assert_at_rest(recording: Path) -> None:
    """The recording is a valid file and the arm it measured ended (all but) still: every joint under 2 % of its
    speed limit (3.6 deg/s on the wx250s; the twin's servos settle a tick or two behind the braking command)."""
    arm = load("wx250s")
    measured = read_trajectory(recording, arm)
    assert len(measured) >= 10
    speed = np.abs(measured.q[-1] - measured.q[-2]) / (measured.t[-1] - measured.t[-2])
    assert np.all(speed < 0.02 * arm.max_velocity), np.degrees(speed)


def test_ctrl_c_during_jog_stops_the_arm_and_exits_130(start, tmp_path: Path) -> None:
    rec = tmp_path / "jog.csv"
    goal = load("wx250s").fk(np.radians([40.0, -20.0, 20.0, 0.0, 30.0, 0.0]))[:3, 3]
    process = start(
        *("jog", config("wx250s"), "--to", *map(str, goal), "--path", "joint"),
        *("--duration", "60", "--realtime", "--record", str(rec)),
    )
    wait_until(lambda: data_rows(rec) >= 20, "the jog to be moving", TIMEOUT)
    interrupt(process, "jog")
    assert_at_rest(rec)
    measured = read_trajectory(rec, load("wx250s"))
    assert measured.t[-1] < 30.0  # it stopped early: the 60 s move did not run to its end


def test_ctrl_c_during_replay_reports_on_stdout_and_exits_130(start, tmp_path: Path) -> None:
    src, rec = tmp_path / "long.csv", tmp_path / "replayed.csv"
    long_trajectory(src, 6000)  # 60 s
    process = start("replay", config("wx250s"), str(src), "--realtime", "--record", str(rec))
    wait_until(lambda: data_rows(rec) >= 50, "the replay to be moving", TIMEOUT)
    stdout = interrupt(process, "replay")
    assert "interrupted after" in stdout and "holding position" in stdout, stdout
    assert "tool xyz [mm]:" in stdout  # where the arm stopped
    assert_at_rest(rec)


@pytest.mark.parametrize("duration", [None, "600"], ids=["until-ctrl-c", "cut-short"])
def test_ctrl_c_is_the_normal_end_of_a_recording(start, tmp_path: Path, duration: str | None) -> None:
    """Ctrl-C ends ``record`` as it is meant to end (exit 0, nothing on stderr): every sample in a valid file and
    a summary of what it holds."""
    out = tmp_path / "rec.csv"
    limit = [] if duration is None else ["--duration", duration]
    process = start("record", config("wx250s"), "--out", str(out), "--torque", "on", "--realtime", *limit)
    wait_until(lambda: data_rows(out) >= 60, "the recording to be under way", TIMEOUT)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0 and not stderr.strip(), (process.returncode, stderr)
    samples = read_trajectory(out, load("wx250s"))  # a valid file: every row complete
    assert len(samples) >= 60
    seconds = f"{len(samples) * 0.01:.2f} s"
    assert f"recorded {len(samples)} samples ({seconds}) to {out}" in stdout, stdout
    assert ("stopped before 600 s" in stdout) == (duration is not None), stdout


def test_ctrl_c_during_warp_writes_nothing_and_exits_130(start, tmp_path: Path) -> None:
    src, out = tmp_path / "long.csv", tmp_path / "warped.csv"
    long_trajectory(src, 100_000)  # seconds of re-solving and gate dry run after the first line
    process = start(
        *("warp", config("wx250s"), str(src), "--sample", "3000", "--by", "0", "0", "2"),
        *("--neighbours", "300", "-o", str(out)),
    )
    assert process.stdout is not None
    first = readline(process.stdout, TIMEOUT)  # said once the file is read and checked, before the re-solve
    assert first.startswith("warping sample 3000"), first
    interrupt(process, "warp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv"]  # no output, no temporary file left


def test_ctrl_c_in_teleop_restores_the_terminal_and_exits_130(terminal: Callable[..., Tmux], tmp_path: Path) -> None:
    errors = tmp_path / "stderr.txt"
    tmux = terminal("interrupt", stderr_to=errors)
    tmux.wait_for(lambda s: readout_idle_at(s) is not None, "the first readout", TIMEOUT)
    tmux.keys("+", "+", "s")
    tmux.wait_for(lambda s: "moving: -x 50 mm" in s, "the step to start", TIMEOUT)
    tmux.keys("C-c")
    screen = tmux.wait_for(lambda s: "tty-end" in s, "armctl to exit", TIMEOUT)
    assert "teleop-exit=130" in screen, screen
    assert "Traceback" not in screen
    assert "icanon" in screen.split() and "echo" in screen.split(), screen  # the terminal was restored
    stderr = errors.read_text()
    assert "Traceback" not in stderr
    assert [line for line in stderr.splitlines() if line.strip()] == ["armctl teleop: interrupted"], stderr
