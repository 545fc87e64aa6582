"""Ctrl-C (SIGINT) in the middle of each long job: exit 130, exactly one stderr line ``armctl CMD: interrupted``,
no traceback, and the job's own promise kept (the arm at rest, every recorded sample in a valid file, no partial
output file) — except ``record``, whose normal end is Ctrl-C: exit 0 and a summary. SIGTERM and SIGHUP are handled like
Ctrl-C, with 143 ``terminated`` and 129 ``hung up`` (a recording so ended is complete, but not a normal end).

Each job is signalled only once it is known to be running — its recording has rows, its first stdout line is out,
the teleop readout is on the screen — and every wait polls with a generous timeout (never a fixed sleep), so a
loaded machine makes the tests slower, not flaky. The jobs run long enough by construction (a 60 s move or file
on the wall clock; a 100 000-sample warp), not by racing a fast command.
"""

from __future__ import annotations

import json
import os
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


# Ctrl-C, and what `systemctl stop` / `docker stop` (SIGTERM) and a closed terminal (SIGHUP) send: each stops a
# job the same way; only the exit code (128 + the signal) and the last word differ.
STOPS = {signal.SIGINT: (130, "interrupted"), signal.SIGTERM: (143, "terminated"), signal.SIGHUP: (129, "hung up")}
each_stop = pytest.mark.parametrize("sig", list(STOPS), ids=[s.name for s in STOPS])


def interrupt(process: subprocess.Popen[str], command: str, sig: signal.Signals = signal.SIGINT) -> str:
    """Send ``sig``; check its exit code, one stderr line ``armctl COMMAND: interrupted`` (``terminated``,
    ``hung up``) and no traceback; the stdout."""
    code, word = STOPS[sig]
    process.send_signal(sig)
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    assert "Traceback" not in stderr, stderr
    assert process.returncode == code, (process.returncode, stderr)
    assert [line for line in stderr.splitlines() if line.strip()] == [f"armctl {command}: {word}"], stderr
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


@each_stop
def test_ctrl_c_during_jog_stops_the_arm_and_exits_130(start, tmp_path: Path, sig: signal.Signals) -> None:
    rec = tmp_path / "jog.csv"
    goal = load("wx250s").fk(np.radians([40.0, -20.0, 20.0, 0.0, 30.0, 0.0]))[:3, 3]
    process = start(
        *("jog", config("wx250s"), "--to", *map(str, goal), "--path", "joint"),
        *("--duration", "60", "--realtime", "--record", str(rec)),
    )
    wait_until(lambda: data_rows(rec) >= 20, "the jog to be moving", TIMEOUT)
    interrupt(process, "jog", sig)
    assert_at_rest(rec)
    measured = read_trajectory(rec, load("wx250s"))
    assert measured.t[-1] < 30.0  # it stopped early: the 60 s move did not run to its end


@each_stop
def test_ctrl_c_during_replay_reports_on_stdout_and_exits_130(start, tmp_path: Path, sig: signal.Signals) -> None:
    src, rec = tmp_path / "long.csv", tmp_path / "replayed.csv"
    long_trajectory(src, 6000)  # 60 s
    process = start("replay", config("wx250s"), str(src), "--realtime", "--record", str(rec))
    wait_until(lambda: data_rows(rec) >= 50, "the replay to be moving", TIMEOUT)
    stdout = interrupt(process, "replay", sig)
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


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_stop_signal_ends_a_recording_complete_but_not_normally(start, tmp_path: Path, sig: signal.Signals) -> None:
    """``systemctl stop`` (SIGTERM) or a closed terminal (SIGHUP) keeps every sample, says what the file holds,
    and still exits 143 / 129 with its one line: unlike Ctrl-C it is not the user's normal end."""
    out = tmp_path / "rec.csv"
    process = start("record", config("wx250s"), "--out", str(out), "--torque", "on", "--realtime")
    wait_until(lambda: data_rows(out) >= 60, "the recording to be under way", TIMEOUT)
    stdout = interrupt(process, "record", sig)
    samples = read_trajectory(out, load("wx250s"))
    assert len(samples) >= 60 and f"recorded {len(samples)} samples" in stdout, stdout


@each_stop
def test_ctrl_c_during_warp_writes_nothing_and_exits_130(start, tmp_path: Path, sig: signal.Signals) -> None:
    src, out = tmp_path / "long.csv", tmp_path / "warped.csv"
    long_trajectory(src, 100_000)  # seconds of re-solving and gate dry run after the first line
    process = start(
        *("warp", config("wx250s"), str(src), "--sample", "3000", "--by", "0", "0", "2"),
        *("--neighbours", "300", "-o", str(out)),
    )
    assert process.stdout is not None
    first = readline(process.stdout, TIMEOUT)  # said once the file is read and checked, before the re-solve
    assert first.startswith("warping sample 3000"), first
    interrupt(process, "warp", sig)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv"]  # no output, no temporary file left


def test_ctrl_c_in_teleop_restores_the_terminal_and_exits_130(terminal: Callable[..., Tmux], tmp_path: Path) -> None:
    errors = tmp_path / "stderr.txt"
    tmux = terminal("interrupt", stderr_to=errors)
    tmux.wait_for(lambda s: readout_idle_at(s) is not None, "the first readout", TIMEOUT)
    tmux.keys("m", "+", "+", "s")  # step mode: a 50 mm step
    tmux.wait_for(lambda s: "moving: -x 50 mm" in s, "the step to start", TIMEOUT)
    tmux.keys("C-c")
    screen = tmux.wait_for(lambda s: "tty-end" in s, "armctl to exit", TIMEOUT)
    assert "teleop-exit=130" in screen, screen
    assert "Traceback" not in screen
    assert "icanon" in screen.split() and "echo" in screen.split(), screen  # the terminal was restored
    stderr = errors.read_text()
    assert "Traceback" not in stderr
    assert [line for line in stderr.splitlines() if line.strip()] == ["armctl teleop: interrupted"], stderr


def _armctl_pid(tmux: Tmux) -> int:
    """The pid of the armctl process the tmux session's shell runs (its only child)."""
    shell = int(tmux("list-panes", "-t", "t", "-F", "#{pane_pid}").split()[0])
    children = Path(f"/proc/{shell}/task/{shell}/children").read_text().split()
    assert len(children) == 1, children
    return int(children[0])


def test_sigterm_in_teleop_restores_the_terminal_and_exits_143(terminal: Callable[..., Tmux], tmp_path: Path) -> None:
    errors = tmp_path / "stderr.txt"
    tmux = terminal("terminate", stderr_to=errors)
    tmux.wait_for(lambda s: readout_idle_at(s) is not None, "the first readout", TIMEOUT)
    tmux.keys("m", "+", "+", "s")  # step mode: a 50 mm step
    tmux.wait_for(lambda s: "moving: -x 50 mm" in s, "the step to start", TIMEOUT)
    os.kill(_armctl_pid(tmux), signal.SIGTERM)
    screen = tmux.wait_for(lambda s: "tty-end" in s, "armctl to exit", TIMEOUT)
    assert "teleop-exit=143" in screen, screen
    assert "icanon" in screen.split() and "echo" in screen.split(), screen  # the terminal was restored
    stderr = errors.read_text()
    assert "Traceback" not in stderr
    assert [line for line in stderr.splitlines() if line.strip()] == ["armctl teleop: terminated"], stderr


def test_a_terminated_replay_prints_one_json_object(start, tmp_path: Path) -> None:
    src, rec = tmp_path / "long.csv", tmp_path / "replayed.csv"
    long_trajectory(src, 6000)
    process = start("replay", config("wx250s"), str(src), "--realtime", "--record", str(rec), "--json")
    wait_until(lambda: data_rows(rec) >= 50, "the replay to be moving", TIMEOUT)
    stdout = interrupt(process, "replay", signal.SIGTERM)
    (line,) = [line for line in stdout.splitlines() if line.strip()]  # its own report, no second object
    report = json.loads(line)
    assert report["ok"] is False and report["success"] is False and 0 <= report["ticks"] < 6000, report
