"""``armctl sim-bus`` like a powered arm: it starts holding the home pose (``--start home``, the default), so the
README's jog picks the same IK branch as on the twin; ``--start limp`` is torque off; it answers only at its baud
rate, so ``scan`` over every standard rate lists each servo once."""

from __future__ import annotations

import json
import math
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl.dynamixel.servo_map import ServoMap
from tests.helpers import (
    SdkReader,
    assert_clean_error,
    check_reads,
    config,
    load,
    readline,
    start_sim_bus,
    stop_process,
    sweep,
)
from tests.helpers import run_armctl as run

README_JOG = ("--to", "0.30", "0.10", "0.25", "--rpy", "0", "30", "0", "--path", "joint", "--json")


@pytest.fixture
def sim_bus() -> Iterator[Callable[..., tuple[str, str]]]:
    """``port, banner = sim_bus(*args)``: ``armctl sim-bus ARGS`` in the background, stopped afterwards."""
    started: list[subprocess.Popen[str]] = []

    def start(*args: str) -> tuple[str, str]:
        process, port = start_sim_bus(*args)
        started.append(process)
        assert process.stderr is not None
        return port, readline(process.stderr)

    yield start
    for process in started:
        stop_process(process)


def test_the_readme_jog_takes_the_same_branch_on_sim_bus_as_on_the_twin(sim_bus) -> None:
    port, banner = sim_bus(config("wx250s"))
    assert "holding the home pose, torque on" in banner and "1000000 bps only" in banner
    twin = run("jog", config("wx250s"), *README_JOG)
    bus = run("jog", config("wx250s"), *README_JOG, "--backend", "dynamixel", "--port", port)
    assert twin.returncode == 0 and bus.returncode == 0, (twin.stderr, bus.stderr)
    q_twin, q_bus = (np.radians(json.loads(r.stdout)["q_deg"]) for r in (twin, bus))
    assert np.abs(q_bus - q_twin).max() < math.radians(1.0), (np.degrees(q_twin), np.degrees(q_bus))


def test_scan_over_every_rate_lists_each_servo_once(sim_bus) -> None:
    """A bus at 57600 bps (not the arm's 1 Mbps): a scan over every standard rate, below and above it, finds
    each servo once, there only; asked at 1 Mbps alone, nobody answers. (One bus for both: each rate a scan
    tries costs the SDK's broadcast-ping wait, about 11 s for all eight.)"""
    arm = load("open_manipulator_x")
    port, banner = sim_bus(config("open_manipulator_x"), "--physics", "profile", "--baud", "57600")
    assert "57600 bps only" in banner
    assert run("scan", "--port", port, "--baud", "1000000").returncode == 1  # nobody answers at 1 Mbps
    result = run("scan", "--port", port, "--json")
    assert result.returncode == 0, result.stderr
    servos = json.loads(result.stdout)["servos"]
    ids = [s["id"] for s in servos]
    assert sorted(ids) == sorted(c.servo.id for c in (*arm.joints, arm.gripper) if c.servo is not None)
    assert {s["baud"] for s in servos} == {57600}


def test_start_limp_is_torque_off(sim_bus) -> None:
    port, banner = sim_bus(config("open_manipulator_x"), "--physics", "profile", "--start", "limp")
    assert "limp, torque off" in banner
    # torque off: reboot needs no --force (it refuses servos holding the arm)
    result = run("reboot", config("open_manipulator_x"), "--port", port)
    assert result.returncode == 0, result.stderr
    port, _ = sim_bus(config("open_manipulator_x"), "--physics", "profile")
    assert run("reboot", config("open_manipulator_x"), "--port", port).returncode == 1  # home: torque on, refused


def test_a_hand_moves_the_limp_arm_along_a_file_from_the_first_instruction(sim_bus, tmp_path: Path) -> None:
    """Two processes, the real SDK between them: every servo of the wx250s (mirrored shoulder and elbow servos,
    the gripper) reads the file at the hand's time, which starts at the first instruction (a ping here)."""
    arm = load("wx250s")
    trajectory = sweep(arm)
    path = armctl.write_trajectory(tmp_path / "hand.csv", arm, trajectory, rate_hz=100)
    port, banner = sim_bus(config("wx250s"), "--hand", str(path))  # the twin behind it, the default
    assert "(twin, limp, torque off, moved by hand along" in banner and "201 samples, 2.000 s" in banner
    reader = SdkReader(port, sorted(ServoMap.from_arm(arm).ids))
    try:
        before = time.monotonic()
        reader.ping(1)  # the first instruction: the hand starts
        after = time.monotonic()
        reads = []
        while time.monotonic() < after + trajectory.duration + 0.3:
            reads.append(reader.read())
            time.sleep(0.1)
        check_reads(trajectory, arm, reads, (before, after))
        assert max(abs(v) for _, _, r in reads for _, v in r.values()) > 20  # it moved (velocity units)
    finally:
        reader.close()


@pytest.mark.parametrize(
    "extra, words",
    [
        (("--hand", "missing.csv"), ("missing.csv",)),
        (("--hand", "BAD"), ("BAD", "line")),
        (("--loop",), ("--loop", "--hand")),
        (("--hand", "BAD", "--start", "home"), ("--hand", "--start")),
    ],
)
def test_a_bad_hand_is_one_line_and_exit_2(tmp_path: Path, extra: tuple[str, ...], words: tuple[str, ...]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,waist,shoulder,elbow,forearm_roll,wrist_angle,wrist_rotate\n0,0,0,0,0,0,zero\n")
    args = [str(bad) if a == "BAD" else str(tmp_path / a) if a == "missing.csv" else a for a in extra]
    words = tuple(str(bad) if w == "BAD" else w for w in words)
    result = run("sim-bus", config("wx250s"), *args, timeout=60)
    assert_clean_error(result, 2, *words)


def test_a_shadow_servo_that_would_fight_is_refused_in_one_line(sim_bus) -> None:
    """The shoulder's shadow of an emulated wx250s reset to Drive Mode 0 (the factory's, not Interbotix's): a
    motion command refuses to connect, one line naming the servo and the fix, exit 1, and nothing moves."""
    port, _ = sim_bus(config("wx250s"), "--physics", "profile", "--start", "limp")
    reader = SdkReader(port, [2, 3])
    try:
        reader.write(3, 10, 0, 1)  # Drive Mode (EEPROM, torque off): the reverse bit cleared
        before = reader.read()[2]
    finally:
        reader.close()
    result = run("go", config("wx250s"), "home", "--backend", "dynamixel", "--port", port)
    assert_clean_error(result, 1, "servo 3 (shoulder, secondary)", "would fight", "secondary_direction = -1")
    reader = SdkReader(port, [2, 3])
    try:
        assert reader.read()[2] == before  # limp and where it was
    finally:
        reader.close()
