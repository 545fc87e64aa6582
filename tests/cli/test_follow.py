"""``armctl follow`` end to end: the installed command between ``sim-bus`` processes (the leader limp, moved by
``--hand FILE``; the follower the twin behind its emulated servos), judged from what ``--record`` wrote and read
back with armctl's own trajectory reader; and its refusals. Nothing here is timed: waits poll with generous
timeouts, and tracking is judged on the 95th percentile (a stalled machine lets the leader run ahead for a tick or
two; the strict 2° bound on every tick is checked in-process, on a simulated clock, in tests/follow/test_loop.py).

Bimanual runs the ALOHA rig with both followers on ``--backend sim`` (the twins in the follow process) and the two
leaders each on its own ``sim-bus --hand``: four sim-bus processes at once (two twins among them) and the follow
loop would starve on a shared 2-core CI machine, while what is bimanual here — two leaders on two buses, one
clock, two gates — is all kept.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl.follow.record import record_paths
from armctl.motion.trajectory import Trajectory
from tests.helpers import (
    ROOT,
    assert_clean_error,
    command_line,
    config,
    data_rows,
    load,
    readline,
    run_armctl,
    start_sim_bus,
    stop_process,
    wait_until,
)

CENTRE = np.radians([25.0, -25.0, 20.0, 15.0, 35.0, -20.0])
HOLD = 3.0  # s the hand holds the leader still at the start (the follower approaches meanwhile)


def hand_file(path: Path, arm: armctl.Arm, mirror: bool = False, seconds: float = 30.0) -> Path:
    """A hand's motion for ``arm``: still at CENTRE for HOLD s, then every joint on a 10° sine at 0.15 Hz (9.4°/s
    at the peak: the smoother's lag is 0.3°, the twin servo's own about as much again), the gripper opening and
    closing."""
    t = np.arange(0.0, seconds, 0.01)
    s = np.maximum(0.0, t - HOLD)
    q = CENTRE + math.radians(10.0) * np.sin(2 * math.pi * 0.15 * s)[:, None]
    q = q * (np.array([-1, 1, 1, -1, 1, -1]) if mirror else 1)
    g = arm.gripper
    grip = (g.closed + g.open) / 2 + (g.open - g.closed) / 4 * np.sin(s)
    armctl.write_trajectory(path, arm, Trajectory(t, q, grip), rate_hz=100)
    return path


def tracking(
    record: Path, leader: armctl.Arm, follower: armctl.Arm, after: float, pair: str | None = None
) -> tuple[np.ndarray, Trajectory, Trajectory]:
    """|follower measured − leader| (N, n) rad over the ticks from ``after`` s (the approach's end) on: the
    follower measured at the end of a tick against the leader read at the start of the next (the same instant),
    with the measured and commanded trajectories as read back."""
    measured_path, leader_path, command_path = record_paths(record, pair)
    measured = armctl.read_trajectory(measured_path, follower)
    lead = armctl.read_trajectory(leader_path, leader)
    command = armctl.read_trajectory(command_path, follower)
    rows = {t: k for k, t in enumerate(np.round(measured.t, 6))}
    errors = []
    for k in range(1, len(lead)):
        previous = rows.get(round(float(lead.t[k - 1]), 6))
        if previous is not None and lead.t[k - 1] >= after:
            errors.append(np.abs(measured.q[previous] - lead.q[k]))
    return np.array(errors), measured, command


def test_follow_tracks_stays_in_limits_and_brakes_when_the_leader_bus_dies(tmp_path: Path) -> None:
    lead, fol = load("wx250s"), load("vx300s")
    leader_bus, lport = start_sim_bus(
        config("wx250s"), "--hand", str(hand_file(tmp_path / "hand.csv", lead)), "--physics", "profile"
    )
    follower_bus, fport = start_sim_bus(config("vx300s"))
    record = tmp_path / "run.csv"
    follow = subprocess.Popen(
        [
            *command_line(),
            "follow",
            config("wx250s"),
            config("vx300s"),
            "--leader-port",
            lport,
            "--port",
            fport,
            "--record",
            str(record),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert follow.stdout is not None and follow.stderr is not None
        line = readline(follow.stdout, timeout=90)
        assert line.startswith("pair vx300s: follower at the leader's pose after"), line
        approach = float(line.split("after ")[1].split(" s")[0])
        assert approach < HOLD + 5.0, line
        # track for a while: 450 more rows (≥ 4.5 s of the sine), then kill the leader's bus outright
        start = data_rows(record)
        wait_until(lambda: data_rows(record) > start + 450, "450 more recorded ticks", timeout=120)
        leader_bus.send_signal(signal.SIGKILL)
        follow.wait(timeout=60)
        out, err = follow.communicate(timeout=30)
        assert follow.returncode == 1, (out, err)
        assert "Traceback" not in err
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1 and "leader lost" in lines[0] and "braked and holds" in lines[0], err
        assert "follow ended" in out, out  # the summary came first
    finally:
        stop_process(follow)
        stop_process(leader_bus)
        stop_process(follower_bus)
    errors, measured, command = tracking(record, lead, fol, approach)
    tracked = errors
    assert len(tracked) > 300, len(tracked)
    worst = np.degrees(tracked.max(axis=1))
    assert np.percentile(worst, 95) < 2.0 and np.median(worst) < 1.0, np.percentile(worst, [50, 95, 100])
    # never beyond the follower's limits, measured or commanded; commands never faster than the limits allow
    for traj in (measured, command):
        assert np.all((traj.q >= fol.lower - 1e-9) & (traj.q <= fol.upper + 1e-9))
    # the gate's step cap: never more than max velocity × one period (100 Hz) per command
    assert np.all(np.abs(np.diff(command.q, axis=0)) <= fol.max_velocity * 0.01 + 1e-9)
    # it braked: the last commands slow down to a stand-still and hold
    tail = np.abs(np.diff(command.q[-5:], axis=0)).max(axis=1)
    assert tail[-1] == 0.0, np.degrees(tail)


def test_bimanual_rig_two_pairs_on_one_clock_ended_by_ctrl_c(tmp_path: Path) -> None:
    rig = armctl.load_rig(config("rigs/aloha_bimanual"))
    lead, fol = rig.arm("left_leader").arm, rig.arm("left_follower").arm
    names = ("left_follower", "right_follower")
    buses, ports = [], []
    record = tmp_path / "bi.csv"
    follow = None
    try:
        for name, mirror in (("left", False), ("right", True)):
            hand = hand_file(tmp_path / f"{name}.csv", lead, mirror)
            bus, port = start_sim_bus(config("wx250s"), "--hand", str(hand), "--physics", "profile")
            buses.append(bus)
            ports.append(port)
        follow = subprocess.Popen(
            [
                *command_line(),
                "follow",
                config("rigs/aloha_bimanual"),
                "--backend",
                "sim",
                "--port",
                f"left_leader={ports[0]}",
                "--port",
                f"right_leader={ports[1]}",
                "--record",
                str(record),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        files = [record_paths(record, n)[0] for n in names]
        wait_until(lambda: min(data_rows(f) for f in files) > 650, "650 ticks of each pair", timeout=150)
        follow.send_signal(signal.SIGINT)  # Ctrl-C: the normal end
        out, err = follow.communicate(timeout=60)
    finally:
        if follow is not None:
            stop_process(follow)  # type: ignore[arg-type]
        for bus in buses:
            stop_process(bus)
    assert follow.returncode == 0, (out, err)
    assert err.strip() == "" and "follow stopped (Ctrl-C)" in out
    for n in names:
        assert f"pair {n}: follower at the leader's pose after" in out
    waists = []
    for n in names:
        approach = float(re.search(rf"pair {n}: follower at the leader's pose after ([0-9.]+) s", out)[1])  # type: ignore[index]
        errors, measured, command = tracking(record, lead, fol, approach, n)
        tracked = np.degrees(errors.max(axis=1))
        assert len(tracked) > 300 and np.percentile(tracked, 95) < 2.0, np.percentile(tracked, [50, 95, 100])
        for traj in (measured, command):
            assert np.all((traj.q >= fol.lower - 1e-9) & (traj.q <= fol.upper + 1e-9))
        assert np.array_equal(command.q[-1], command.q[-2])  # braked to rest, holding
        waists.append(np.degrees(np.median(measured.q[len(measured) // 4 :, 0])))
    # each follower went its own leader's way: the right one's waist mirrored (about -25°, the left's +25°)
    assert waists[0] > 15.0 and waists[1] < -15.0, waists


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["{rig_no_pairs}"], ["has no [[pair]]"]),
        ([config("rigs/koch_leader_follower"), "--pair", "nope"], ["no pair 'nope'", "pairs: follower"]),
        ([config("koch_v1_1_leader"), config("vx300s"), "--backend", "sim"], ["map.waist.leader"]),
        ([config("rigs/koch_leader_follower"), "--port", "x"], ["ARM=PORT"]),
        ([config("wx250s"), config("vx300s"), "--pair", "p"], ["--pair is for a rig"]),
        ([config("rigs/aloha_bimanual")], ["are both on /dev/ttyUSB0", "its own port"]),
    ],
)
def test_refusals_are_one_line_exit_2(tmp_path: Path, args: list[str], words: list[str]) -> None:
    no_pairs = tmp_path / "solo.toml"
    no_pairs.write_text(f'name = "solo"\n[[arm]]\nname = "a"\nfile = "{ROOT}/hardware_configs/wx250s.toml"\n')
    result = run_armctl("follow", *[a.replace("{rig_no_pairs}", str(no_pairs)) for a in args])
    assert_clean_error(result, 2, *words)


def test_an_existing_record_file_is_kept_without_force(tmp_path: Path) -> None:
    kept = tmp_path / "run.leader.csv"  # one of the three files --record FILE writes
    kept.write_text("mine\n")
    result = run_armctl(
        "follow",
        config("wx250s"),
        config("vx300s"),
        "--leader-port",
        "/dev/armctl-no-such-port",
        "--backend",
        "sim",
        "--record",
        str(tmp_path / "run.csv"),
    )
    assert_clean_error(result, 2, "run.leader.csv")
    assert kept.read_text() == "mine\n" and not (tmp_path / "run.csv").exists()


def test_a_missing_leader_port_is_one_line_exit_1() -> None:
    result = run_armctl(
        "follow", config("wx250s"), config("vx300s"), "--leader-port", "/dev/armctl-no-such-port", "--backend", "sim"
    )
    assert_clean_error(result, 1, "/dev/armctl-no-such-port")
