"""Every file armctl writes comes back: the round-trip matrix of issue 11.

For the OpenMANIPULATOR-X and the wx250s, on the twin (``--backend sim``) and through ``armctl sim-bus`` (one
emulated bus per arm, shared by its cases), every way of writing a trajectory file — ``record`` with torque off
and on, ``jog --record``, ``replay --record``, ``gripper --record``, ``teleop --record`` driven in a real terminal
(tmux) with a gripper close, and ``warp``/``deform`` output — is replayed with default flags (exit 0, the replayed
joints' path within 1 deg, the gripper within 1 deg at its best shift and at its end, of the file as
conditioned: clamped into the limits, cut where a limp arm comes to rest on the table, re-timed where too fast;
compared at the time shift that fits best, ``align``) and plotted (exit 0). A ``warp --by 0 0 0.0001`` of a sim-bus recording changes its duration by less than 1 %.

Teleop runs the installed command in a terminal; the other jobs run ``armctl``'s own entry point in this process
(the same parser, handler and exit codes, without a second of interpreter start-up each). Short recordings keep
it quick; every wait polls with a timeout, none is a wall-clock bound.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import shlex
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from armctl import cli
from armctl.motion.conditioning import condition
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory
from tests.helpers import (
    Tmux,
    align,
    command_line,
    config,
    load,
    path_distance,
    readout_idle_at,
    run_armctl,
    start_sim_bus,
    stop_process,
)

ARMS = ("open_manipulator_x", "wx250s")
TIMEOUT = 120.0  # s: for any one wait, on a loaded machine
GRIPPER_BOUND = 1.0  # deg: along the way and at the end, nothing grasped (see assert_comes_back)


@pytest.fixture(scope="module", params=ARMS)
def arm_name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture(scope="module")
def bus(arm_name: str) -> Iterator[str]:
    """``armctl sim-bus`` of the arm for every sim-bus case of it: its port."""
    process, port = start_sim_bus(config(arm_name), "--physics", "twin", timeout=TIMEOUT)
    yield port
    stop_process(process)


def backend_flags(backend: str, port: str) -> list[str]:
    return ["--backend", "sim"] if backend == "twin" else ["--backend", "dynamixel", "--port", port]


# What a busy host does to a job on sim-bus (issue 11, item 4, handled apart): the emulator, another process,
# answers late (a Ping or a read unanswered) or armctl's loop stalls past the Bus Watchdog. Such a job is run
# again, at most RETRIES times in all; any other failure fails the test at once. (Beside two busy loops, with
# the link's present timeouts, a job met three such failures in a row in 7 of 16 sim-bus cases: the link's
# timeouts under load are being changed apart, armctl.dynamixel.link.)
HOST_STALLS = ("no answer (timeout)", "no answer to Ping", "by the Bus Watchdog")
RETRIES, RETRY_PAUSE = 5, 1.0  # attempts, s between them
# s between two samples of a recording (2.5 control periods: a sample or more is missing, the host stalled the
# recorder): a gripper closing at 250 deg/s moves 6 deg in such a gap, which the file does not hold (measured: a
# 59 ms gap during a teleop close left 2.1 deg that no replay could retrace, 5 times in 5)
HOST_GAP = 0.025


def run(*args: str) -> subprocess.CompletedProcess[str]:
    """``armctl ARGS`` through its entry point in this process: exit code, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    return subprocess.CompletedProcess(["armctl", *args], code, out.getvalue(), err.getvalue())


def run_ok(*args: str, subprocess_run: bool = False) -> subprocess.CompletedProcess[str]:
    """``armctl ARGS`` that must exit 0 (run again if the host stalled it, see HOST_STALLS: jobs that write a
    file are given ``--force``, since the stalled attempt may have begun it); ``subprocess_run``: the installed
    command in a process of its own, as a user runs it."""
    for attempt in range(RETRIES):
        if attempt:
            time.sleep(RETRY_PAUSE)  # the next attempt outside the stall, not inside it
        result = run_armctl(*args, timeout=TIMEOUT) if subprocess_run else run(*args)
        if result.returncode == 0 or not any(stall in result.stderr for stall in HOST_STALLS):
            break
    return ok(result)


def ok(result: subprocess.CompletedProcess[str]) -> subprocess.CompletedProcess[str]:
    assert result.returncode == 0, (result.args, result.stdout, result.stderr)
    return result


def teleop_recording(arm_name: str, flags: list[str], out: Path) -> None:
    """``armctl teleop --record`` in a real terminal: a +x step, the gripper closed (to its stop), quit."""
    if shutil.which("tmux") is None:
        pytest.skip("tmux is not installed (apt-get install tmux)")
    command = shlex.join([*command_line(), "teleop", config(arm_name), *flags, "--record", str(out)])
    tmux = Tmux(f"roundtrip-{arm_name}", f"{command}; echo teleop-exit=$?; sleep 60")
    try:
        tmux.wait_for(lambda s: readout_idle_at(s) is not None and "> ready" in s, "the first readout", TIMEOUT)
        tmux.keys("w")
        tmux.wait_for(lambda s: "done" in s and readout_idle_at(s) is not None, "the +x step", TIMEOUT)
        g = load(arm_name).gripper
        assert g is not None
        tmux.keys("c")
        tmux.wait_for(lambda s: _near(_gripper_deg(s), math.degrees(g.closed)), "the gripper to close", TIMEOUT)
        tmux.keys("q")
        screen = tmux.wait_for(lambda s: "teleop-exit=" in s, "armctl to exit", TIMEOUT)
        assert "teleop-exit=0" in screen, screen
    finally:
        tmux.close()


def _gripper_deg(screen: str) -> float | None:
    found = re.search(r"gripper (-?[0-9.]+) deg", screen)
    return float(found.group(1)) if found else None


def _near(value: float | None, target: float, within: float = 1.0) -> bool:
    return value is not None and abs(value - target) <= within


def gripper_of(trajectory: Trajectory) -> Trajectory:
    """The gripper (rad) of a trajectory that recorded one, as a one-column trajectory."""
    assert trajectory.gripper is not None
    return Trajectory(trajectory.t, trajectory.gripper[:, None])


def moving_gap(trajectory: Trajectory) -> float:
    """The longest time (s) between two samples of a recording across which its gripper moved (0 if it never
    did)."""
    assert trajectory.gripper is not None
    moved = np.diff(trajectory.gripper) != 0.0
    return float(np.diff(trajectory.t)[moved].max(initial=0.0))


def gripper_misses(expected: Trajectory, played: Trajectory) -> list[str]:
    """How a replayed gripper missed the file as conditioned (empty: it did not): its end, and along the way at
    its own best shift (``align``), each within GRIPPER_BOUND."""
    if expected.gripper is None or played.gripper is None:
        return []
    misses = []
    end = math.degrees(abs(float(played.gripper[-1]) - float(expected.gripper[-1])))
    if not end < GRIPPER_BOUND:
        misses.append(f"gripper end {end:.2f} deg")
    # (a file recorded through a host stall while its gripper moved does not say how it moved in the gap:
    # nothing can retrace that, so only its end is judged)
    if moving_gap(expected) <= HOST_GAP:
        along = math.degrees(float(align(gripper_of(expected), gripper_of(played)).max()))
        if not along < GRIPPER_BOUND:
            misses.append(f"gripper {along:.2f} deg")
    return misses


def assert_comes_back(arm_name: str, flags: list[str], path: Path, tmp_path: Path) -> None:
    """``replay`` (default flags) exits 0 and follows the file as conditioned within 1 deg; ``plot`` exits 0.

    The gripper follows the file at its own best shift and ends where the file does, both within GRIPPER_BOUND:
    replay commands it the goal that makes its servo's drive model retrace the file
    (armctl.cli.motion_cmds.gripper_lead) and waits for it to come to rest (nothing is grasped here: tighter
    than GRIPPER_TOLERANCE, which lets a close on an object count as done). Through sim-bus a replay that
    misses (the gripper, or the joints' path by 1 deg or more) is replayed again, at most RETRIES times in all:
    the emulator is another process on the wall clock, and a busy host delays the stream and starves the
    emulator's physics (gripper beside two busy loops: 0.6-4.4 deg, 1.5-25 deg with the old lead; 0.2-0.6 deg
    on a quieter host; the joints 1.0-2.4 deg at load 6-8, 0.1-0.9 deg at load 2). A replay that misses every
    time still fails. On the twin (simulated time) one replay is judged, strictly."""
    arm = load(arm_name)
    replayed = tmp_path / f"{path.stem}-replayed.csv"
    expected = condition(arm, read_trajectory(path, arm), source=str(path)).trajectory
    misses: list[list[str]] = []
    for attempt in range(RETRIES):
        if attempt:
            time.sleep(RETRY_PAUSE)
        result = run_ok("replay", config(arm_name), str(path), *flags, "--record", str(replayed), "--force")
        played = read_trajectory(replayed, arm)
        # the joints in space, along the path: a busy machine delays ticks and the stream then catches up (a
        # timing that varies, up to 1.7 deg at one best shift on a loaded host), not a path that differs
        error = math.degrees(path_distance(Trajectory(expected.t, expected.q), Trajectory(played.t, played.q)))
        misses.append(gripper_misses(expected, played) + ([f"joints {error:.2f} deg"] if error >= 1.0 else []))
        if not misses[-1] or "--port" not in flags:
            break
    assert not misses[-1], (path.name, misses, result.stdout)
    run_ok("plot", config(arm_name), str(path), "-o", str(tmp_path / f"{path.stem}.png"))


@pytest.mark.parametrize("backend", ["twin", "sim-bus"])
def test_every_file_armctl_writes_replays_and_plots(arm_name: str, backend: str, bus: str, tmp_path: Path) -> None:
    flags = backend_flags(backend, bus)
    name = config(arm_name)
    arm = load(arm_name)
    home = ["jog", name, "--to", *(["0.20", "0.0", "0.15"]), "--path", "joint", *flags]
    if backend == "sim-bus":  # the shared arm starts where the previous case left it
        run_ok(*home)
    files: dict[str, Path] = {k: tmp_path / f"{k}.csv" for k in ("jog", "on", "teleop", "gripper", "replay")}
    run_ok("jog", name, "--dx", "0.03", "--dz", "0.02", *flags, "--record", str(files["jog"]), "--force")
    # (as a user runs it, a second after the jog: a connection opened within milliseconds of the jog's close
    # finds the emulated arm sagging by up to 10 deg for 0.1 s — a sim-bus transition, reported in issue 11)
    on = ["record", name, "--out", str(files["on"]), "--duration", "0.3", "--torque", "on", *flags, "--force"]
    run_ok(*on, subprocess_run=True)
    teleop_recording(arm_name, flags, files["teleop"])  # ends with the gripper closed
    assert arm.gripper is not None
    half_open = math.degrees(0.5 * (arm.gripper.open + arm.gripper.closed))
    run_ok("gripper", name, f"{half_open:.1f}", *flags, "--record", str(files["gripper"]), "--force")
    run_ok("replay", name, str(files["jog"]), *flags, "--record", str(files["replay"]), "--force")
    mid = str(len(read_trajectory(files["jog"], arm)) // 2)
    files["warp"], files["deform"] = tmp_path / "warp.csv", tmp_path / "deform.csv"
    # a jog is timed at its limits (time-optimal), so a path 20 mm longer cannot keep its time: --retime slows
    # only where the warp needs it (without it warp refuses, naming the factor; the tiny warp below needs none)
    run_ok(
        "warp", name, str(files["jog"]), "--sample", mid, "--by", "0", "0", "20", "--retime", "-o", str(files["warp"])
    )
    # the twist turns the tool frames too, which the wx250s's home (a wrist singularity) follows only slowly
    run_ok("deform", name, str(files["jog"]), "--twist", "20", "--retime", "-o", str(files["deform"]))
    # torque off last: the limp arm falls onto the table (replay follows it up to the first touch)
    files["off"] = tmp_path / "off.csv"
    run_ok("record", name, "--out", str(files["off"]), "--duration", "0.6", "--torque", "off", *flags, "--force")
    if backend == "sim-bus":
        run_ok(*home)  # torque back on, off the table
    for path in files.values():
        assert_comes_back(arm_name, flags, path, tmp_path)


def test_a_tiny_warp_of_a_sim_bus_recording_keeps_its_duration(arm_name: str, bus: str, tmp_path: Path) -> None:
    """1 % of a recording's duration must be more than its sample period for the bound to mean anything: the
    jog takes 1.5 s (a time-optimal one of 30 mm takes 0.3 s, 1 % of which is a third of a 10 ms tick). Both
    durations are compared: the files' own, and the files' as replay plays them (their conditioning). A host
    that stalled the jog's loop leaves kinks in the recording that replay re-times whether it is edited or not
    (measured beside two busy loops: 1.3-3.1 %); the edit, judged by the same rule, leaves that to replay and
    adds nothing to it."""
    flags = backend_flags("sim-bus", bus)
    name, rec, warped = config(arm_name), tmp_path / "jog.csv", tmp_path / "warped.csv"
    run_ok("jog", name, "--to", "0.20", "0.0", "0.15", "--path", "joint", *flags)  # from where the last case left it
    run_ok("jog", name, "--dx", "0.03", "--dz", "-0.02", "--duration", "1.5", *flags, "--record", str(rec), "--force")
    arm = load(arm_name)
    recording = read_trajectory(rec, arm)
    mid = str(len(recording) // 2)
    result = run_ok("warp", name, str(rec), "--sample", mid, "--by", "0", "0", "0.0001", "-o", str(warped))
    edited = read_trajectory(warped, arm)
    assert np.isfinite(edited.duration)
    assert abs(edited.duration / recording.duration - 1.0) < 0.01, (recording.duration, edited.duration, result.stdout)
    before = condition(arm, recording, source=str(rec)).trajectory.duration
    after = condition(arm, edited, source=str(warped)).trajectory.duration
    assert abs(after / before - 1.0) < 0.01, (recording.duration, before, after, result.stdout)
