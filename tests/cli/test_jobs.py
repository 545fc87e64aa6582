"""The user's jobs through the installed CLI on the twin: jog, line moves, record → replay, bad files (Ctrl-C:
``test_interrupt.py``).

Each command runs ``armctl … --backend sim`` (the default) in a subprocess, as a user would.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl.motion.controller import APPROACH_SPEED
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from armctl.transforms import rpy_from_matrix
from tests.helpers import CONFIG_IDS, align, assert_clean_error, config, hand_moved, load
from tests.helpers import run_armctl as run


def _goal_for(arm: armctl.Arm, rng: np.random.Generator) -> np.ndarray:
    """A reachable goal away from home: the FK of a random configuration in the middle of the limits."""
    half = (arm.upper - arm.lower) / 2
    q = np.clip(arm.home + rng.uniform(-0.5, 0.5, arm.n) * np.minimum(half, 1.0), arm.lower, arm.upper)
    return arm.fk(q)


@pytest.mark.parametrize("name", CONFIG_IDS)
def test_jog_reaches_the_goal_within_1mm_and_half_a_degree(name: str) -> None:
    arm = load(name)
    if why := hand_moved(arm):
        pytest.skip(why)
    T = _goal_for(arm, np.random.default_rng(CONFIG_IDS.index(name)))
    xyz = [str(v) for v in T[:3, 3]]
    full_pose = arm.n >= 6
    rpy = [str(v) for v in np.degrees(rpy_from_matrix(T[:3, :3]))] if full_pose else []
    result = run("jog", config(name), "--to", *xyz, *(["--rpy", *rpy] if rpy else []), "--path", "joint", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["success"] is True
    # joints: q_deg, or on an arm with a prismatic joint q in SI with q_units (as ik --json)
    joints = "q" if arm.has_prismatic else "q_deg"
    assert {"xyz", "rpy_deg", joints, "pos_err_m", "success"} <= set(data)
    q = np.array(data["q"]) if arm.has_prismatic else np.radians(data["q_deg"])
    if arm.has_prismatic:
        assert data["q_units"] == ["m" if p else "rad" for p in arm.prismatic] and "q_deg" not in data
    measured = np.array(data["xyz"])
    assert np.linalg.norm(measured - T[:3, 3]) < 1e-3
    if full_pose:
        R = armctl.rpy_to_matrix(np.radians(data["rpy_deg"]))
        angle = np.linalg.norm(armctl.transforms.rotvec_from_matrix(R @ T[:3, :3].T))
        assert math.degrees(angle) < 0.5
    assert arm.fk(q)[:3, 3] == pytest.approx(measured, abs=1e-9)


@pytest.mark.parametrize("name", ["wx250s", "open_manipulator_x"])
def test_a_straight_line_stays_within_1mm_of_the_line(name: str, tmp_path: Path) -> None:
    arm = load(name)
    start = arm.fk(arm.home)[:3, 3]
    goal = start + np.array([-0.08, 0.10, -0.08])
    rec = tmp_path / "line.csv"
    result = run("jog", config(name), "--to", *map(str, goal), "--record", str(rec), "--json")
    assert result.returncode == 0, result.stderr
    measured = arm.fk(read_trajectory(rec, arm).q)[:, :3, 3]
    u = (goal - start) / np.linalg.norm(goal - start)
    offsets = measured - start
    off_line = np.linalg.norm(offsets - np.outer(offsets @ u, u), axis=1)
    assert off_line.max() < 1e-3, f"{off_line.max() * 1000:.2f} mm"
    assert np.linalg.norm(measured[-1] - goal) < 1e-3


def test_unreachable_goal_exits_1_and_the_arm_does_not_move(tmp_path: Path) -> None:
    rec = tmp_path / "none.csv"
    result = run("jog", config("wx250s"), "--to", "2", "0", "0.3", "--record", str(rec))
    assert_clean_error(result, 1, "not reachable", "closest")
    assert not rec.exists()  # the recording is created at its first sample


def test_relative_jog_in_the_tool_frame() -> None:
    arm = load("wx250s")
    result = run("jog", config("wx250s"), "--dx", "-0.05", "--frame", "tool", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    home = arm.fk(arm.home)
    expected = home[:3, 3] + home[:3, :3] @ np.array([-0.05, 0.0, 0.0])
    assert np.linalg.norm(np.array(data["xyz"]) - expected) < 1e-3


def test_align_finds_a_shift_between_ticks() -> None:
    """The comparison itself: a copy delayed by 2.1234 s (not a whole number of 10 ms ticks) aligns to within the
    search resolution (1 ms at up to 2 rad/s: 1e-3 rad), where a tick-sized grid would leave 3.4 ms of it."""

    def motion(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.sin(2.0 * t), np.cos(1.3 * t)])

    t = np.arange(0.0, 3.0, 0.01)
    recorded = Trajectory(t, motion(t))
    later = np.arange(0.0, 6.0, 0.01)
    replayed = Trajectory(later, motion(later - 2.1234))
    assert align(recorded, replayed).max() < 1.5e-3
    assert align(recorded, replayed, resolution=0.01).max() > 5e-3  # what a tick-sized grid would have reported


def test_record_then_replay_round_trip_on_the_twin(tmp_path: Path) -> None:
    arm = load("wx250s")
    first, second = tmp_path / "jog.csv", tmp_path / "replay.csv"
    result = run(
        "jog",
        config("wx250s"),
        "--to",
        "0.25",
        "0.15",
        "0.20",
        "--path",
        "joint",
        "--speed",
        "0.5",
        "--record",
        str(first),
    )
    assert result.returncode == 0, result.stderr
    result = run("replay", config("wx250s"), str(first), "--record", str(second), "--json")
    assert result.returncode == 0, result.stderr
    recorded, replayed = read_trajectory(first, arm), read_trajectory(second, arm)
    err = align(recorded, replayed)
    assert math.degrees(err.max()) < 1.0


def test_replay_of_a_far_first_sample_approaches_slowly(tmp_path: Path) -> None:
    arm = load("open_manipulator_x")
    far = np.clip(arm.home + np.radians([60, 30, -40, 50]), arm.lower, arm.upper)
    t = np.arange(50) * 0.02
    plan = Trajectory(t, np.repeat(far[None], 50, axis=0))
    src, rec = tmp_path / "far.csv", tmp_path / "rec.csv"
    write_trajectory(src, arm, plan, rate_hz=50)
    result = run("replay", config("open_manipulator_x"), str(src), "--record", str(rec))
    assert result.returncode == 0, result.stderr
    measured = read_trajectory(rec, arm)
    speed = np.abs(measured.velocities())
    assert np.all(speed.max(axis=0) <= APPROACH_SPEED * arm.max_velocity * 1.1 + 1e-3), np.degrees(speed.max(axis=0))
    assert np.abs(measured.q[-1] - far).max() < math.radians(0.5)


@pytest.mark.parametrize("kind", ["empty", "text", "backwards", "beyond", "too_fast", "junk"])
def test_bad_trajectory_file_exits_2_and_sends_nothing(tmp_path: Path, kind: str) -> None:
    arm = load("wx250s")
    header = f"t,{','.join(arm.joint_names)}\n"
    rows = {
        "empty": "",
        "text": header + "0.0," + ",".join(["0"] * 5) + ",x\n",
        "backwards": header + "0.1," + ",".join(["0"] * 6) + "\n0.0," + ",".join(["0"] * 6) + "\n",
        "beyond": header + "0.0," + ",".join(["0"] * 5) + ",9\n",
        "too_fast": header + "".join(f"{k * 0.01:.2f}," + ",".join([str(0.3 * (k % 2))] * 6) + "\n" for k in range(30)),
        "junk": None,
    }[kind]
    path = tmp_path / f"{kind}.csv"
    if rows is None:
        path.write_bytes(bytes(range(256)))
    else:
        path.write_text(rows)
    rec = tmp_path / "sent.csv"
    result = run("replay", config("wx250s"), str(path), "--record", str(rec))
    assert_clean_error(result, 2, path.name)
    assert not rec.exists()  # refused before the backend was even connected


def test_plot_draws_a_recorded_motion(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="the plot extra (matplotlib) is not installed")
    rec, png = tmp_path / "jog.csv", tmp_path / "traj.png"
    assert run("jog", config("open_manipulator_x"), "--dz", "-0.03", "--record", str(rec)).returncode == 0
    result = run("plot", config("open_manipulator_x"), str(rec), "-o", str(png))
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    (tmp_path / "bad.csv").write_text("t,nope\n0,1\n")
    assert_clean_error(run("plot", config("open_manipulator_x"), str(tmp_path / "bad.csv")), 2, "bad.csv")
