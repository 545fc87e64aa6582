"""The user's jobs on servos: the installed CLI with ``--backend dynamixel`` against an arm that persists across
commands — ``armctl sim-bus`` (the twin behind emulated Protocol 2.0 servos) in another process, or a
VirtualBus in this one when the test needs to inject a fault."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from armctl.dynamixel.protocol2 import HardwareError
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from tests.helpers import ROOT, align, assert_clean_error, command_line, load, start_sim_bus, stop_process
from tests.helpers import run_armctl as run

NAME = "open_manipulator_x"
CONFIG = str(ROOT / "hardware_configs" / f"{NAME}.toml")


@pytest.fixture(scope="module")
def twin_bus():
    """``armctl sim-bus CONFIG --physics twin`` for the whole module: one simulated arm, like hardware."""
    process, port = start_sim_bus(CONFIG, "--physics", "twin")
    yield port
    stop_process(process)


def on_bus(port: str, *args: str) -> subprocess.CompletedProcess[str]:
    return run(*args, "--backend", "dynamixel", "--port", port)


def measured_q(port: str, tmp_path: Path) -> np.ndarray:
    """The arm's joints now, read through the servos (a 50 ms recording with torque held)."""
    out = tmp_path / f"now{time.monotonic_ns()}.csv"
    result = on_bus(port, "record", CONFIG, "--out", str(out), "--duration", "0.05", "--torque", "on")
    assert result.returncode == 0, result.stderr
    return read_trajectory(out, load(NAME)).q[-1]


def test_jog_on_the_servos_reaches_the_goal(twin_bus: str) -> None:
    result = on_bus(twin_bus, "jog", CONFIG, "--to", "0.20", "0.05", "0.15", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["success"] and np.linalg.norm(np.array(data["xyz"]) - [0.20, 0.05, 0.15]) < 1e-3


def test_unreachable_goal_exits_1_and_the_arm_does_not_move(twin_bus: str, tmp_path: Path) -> None:
    before = measured_q(twin_bus, tmp_path)
    assert_clean_error(on_bus(twin_bus, "jog", CONFIG, "--to", "0.9", "0", "0.1"), 1, "not reachable")
    after = measured_q(twin_bus, tmp_path)
    assert np.abs(after - before).max() < math.radians(0.2)


def test_record_then_replay_round_trip_on_the_servos(twin_bus: str, tmp_path: Path) -> None:
    arm = load(NAME)
    assert on_bus(twin_bus, "jog", CONFIG, "--to", "0.20", "0.0", "0.20", "--path", "joint").returncode == 0
    first, second = tmp_path / "jog.csv", tmp_path / "replay.csv"
    result = on_bus(
        twin_bus,
        "jog",
        CONFIG,
        "--to",
        "0.15",
        "0.12",
        "0.12",
        "--path",
        "joint",
        "--speed",
        "0.5",
        "--record",
        str(first),
    )
    assert result.returncode == 0, result.stderr
    # the arm is now at the end of the recording: replay approaches its first sample slowly, then streams it
    result = on_bus(twin_bus, "replay", CONFIG, str(first), "--record", str(second))
    assert result.returncode == 0, result.stderr
    recorded, replayed = read_trajectory(first, arm), read_trajectory(second, arm)
    # the bound; measured 0.18-0.35 deg with the X-series feed-forward in the twin behind the bus. On a
    # busy host a late tick shifts the rest of the replay in time (it catches up within the limits, not by
    # jumping), so the motion is compared as a path; the time-aligned error is shown alongside
    path_err = _path_error(recorded, replayed)
    assert math.degrees(path_err.max()) < 1.0, math.degrees(align(recorded, replayed).max())
    assert replayed.duration >= recorded.duration - 0.05  # played at its recorded pace, not faster


def _path_error(recorded: Trajectory, replayed: Trajectory, substeps: int = 10) -> np.ndarray:
    """Per recorded sample, the joint-space distance (max over joints, rad) to the nearest point of the replayed
    path (its samples joined by straight segments, each cut into ``substeps``): the error of the motion, whatever
    its timing."""
    s = np.linspace(0.0, 1.0, substeps, endpoint=False)
    dense = (replayed.q[:-1, None, :] * (1 - s)[None, :, None] + replayed.q[1:, None, :] * s[None, :, None]).reshape(
        -1, replayed.q.shape[1]
    )
    dense = np.vstack([dense, replayed.q[-1:]])
    return np.array([np.abs(dense - q).max(axis=1).min() for q in recorded.q])


def test_a_servo_fault_during_replay_stops_the_stream(tmp_path: Path) -> None:
    arm = load(NAME)
    t = np.arange(0, 20, 0.02)
    q = np.clip(
        arm.home + 0.4 * np.sin(2 * np.pi * t / 10.0)[:, None] * np.array([1, 0.5, -0.5, 0.5]), arm.lower, arm.upper
    )
    src = tmp_path / "slow.csv"
    write_trajectory(src, arm, Trajectory(t, q), rate_hz=50)
    with VirtualBus.from_arm(arm) as bus:
        proc = subprocess.Popen(
            [*command_line(), "replay", CONFIG, str(src), "--backend", "dynamixel", "--port", bus.port],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        goal = arm.joints[1].servo.id
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(bus.writes_to("Goal Position", servo_id=goal)) < 150:
            time.sleep(0.05)
        bus.raise_hardware_error(goal, HardwareError.OVERLOAD)
        fault_time = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        writes_after = [w for w in bus.writes_to("Goal Position") if w.time > fault_time + 0.05]
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr and "overload" in stderr.lower() and str(goal) in stderr
    assert writes_after == []  # nothing more was sent to the arm once the fault was seen


def test_a_replay_the_arm_did_not_follow_exits_1(tmp_path: Path) -> None:
    """joint1 jammed (something holds it at its start; no servo error): the stream ran, the arm did not."""
    arm = load(NAME)
    t = np.arange(0, 1.5, 0.02)
    q = np.clip(arm.home + 0.3 * np.sin(np.pi * t / 3.0)[:, None] * np.array([1, 0.5, -0.5, 0.5]), arm.lower, arm.upper)
    src = tmp_path / "move.csv"
    write_trajectory(src, arm, Trajectory(t, q), rate_hz=50)
    with VirtualBus.from_arm(arm) as bus:
        jammed = threading.Event()

        def hold() -> None:
            while not jammed.is_set():
                bus.set_present_position_tick(arm.joints[0].servo.id, arm.joints[0].servo.zero_tick)
                time.sleep(0.002)

        holder = threading.Thread(target=hold, daemon=True)
        holder.start()
        try:
            result = on_bus(bus.port, "replay", CONFIG, str(src))
        finally:
            jammed.set()
            holder.join()
    assert_clean_error(result, 1, "did not follow")
    assert "joint1" in result.stderr


def test_a_jog_held_up_past_the_watchdog_mid_motion_resumes_and_reaches_its_goal() -> None:
    """Issue 11: ``jog`` stopped by the host (SIGSTOP, 1.6 s: longer than the 1 s Bus Watchdog) while the arm
    moves: the servos stop themselves (asserted: nothing moves while armctl is stopped), and once armctl runs
    again it finds the arm at rest and healthy, says so, resumes the rest of the motion and exits 0 at its goal."""
    arm = load(NAME)
    with VirtualBus.from_arm(arm) as bus:
        proc = subprocess.Popen(
            [*command_line(), "jog", CONFIG, "--to", "0.12", "0.12", "0.2", "--speed", "0.25", "--json"]
            + ["--backend", "dynamixel", "--port", bus.port],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        waist = arm.joints[0].servo.id
        start = bus.servo(waist).read("Present Position")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and abs(bus.servo(waist).read("Present Position") - start) < 40:
            time.sleep(0.01)  # until the waist has turned 40 ticks (3.5 deg) of its ~40 deg
        proc.send_signal(signal.SIGSTOP)
        try:
            time.sleep(1.3)  # the 1 s watchdog fires ...
            held = [s.read("Present Position") for s in bus.servos]
            time.sleep(0.3)  # ... and the arm stays where it stopped
            assert [s.read("Present Position") for s in bus.servos] == held
            assert all(s.read("Bus Watchdog") == -1 for s in bus.servos)
        finally:
            proc.send_signal(signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "stopped the arm mid-motion" in stderr and "resuming the remaining" in stderr, stderr
    data = json.loads(stdout)
    assert data["success"] and np.linalg.norm(np.array(data["xyz"]) - [0.12, 0.12, 0.2]) < 1e-3
