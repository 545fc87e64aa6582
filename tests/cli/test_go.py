"""``armctl go``: joint-space moves to named poses and to ``--q`` angles, through the planner and the gate, on the
twin and on a persistent simulated arm (``armctl sim-bus``), where going back to the home joints works from
anywhere."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from armctl.model.poses import named_pose
from armctl.motion.trajectory_file import read_trajectory
from tests.helpers import assert_clean_error, config, load, start_sim_bus, stop_process
from tests.helpers import run_armctl as run

REACHED = math.radians(0.5)


def go(*args: str) -> dict:
    result = run("go", *args, "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_go_sleep_on_the_twin_arrives_at_the_vendors_sleep_pose() -> None:
    data = go(config("wx250s"), "sleep")
    assert data["success"] and data["pose"] == "sleep"
    goal = named_pose(load("wx250s"), "sleep")
    np.testing.assert_allclose(np.radians(data["q_deg"]), goal, rtol=0, atol=REACHED)
    np.testing.assert_allclose(np.radians(data["goal_q_deg"]), goal, rtol=0, atol=1e-12)
    assert data["duration_s"] > 0.5  # a planned move from home, not a jump


def test_go_q_moves_to_the_angles_and_records_the_measured_joints(tmp_path: Path) -> None:
    out = tmp_path / "go.csv"
    data = go(config("open_manipulator_x"), "--q", "20", "-30", "40", "10", "--record", str(out))
    assert data["success"] and data["pose"] is None and data["end_error_deg"] < 0.5
    recorded = read_trajectory(out, load("open_manipulator_x"))
    np.testing.assert_allclose(recorded.q[-1], np.radians([20, -30, 40, 10]), rtol=0, atol=REACHED)
    assert np.abs(recorded.q[0]).max() < REACHED  # it started at home: the twin starts there


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["nap"], ("no pose 'nap'", "home, sleep, ready")),
        (["sleep", "--q", "0", "0", "0", "0", "0", "0"], ("not both",)),
        ([], ("pose name", "--q")),
        (["--q", "0", "0"], ("6 angles",)),
        (["--q", "0", "0", "200", "0", "0", "0"], ("elbow", "200", "[-123, 92]")),
    ],
)
def test_bad_goals_are_one_line_and_exit_2(args: list[str], words: tuple[str, ...]) -> None:
    assert_clean_error(run("go", config("wx250s"), *args), 2, *words)


@pytest.fixture(scope="module")
def wx250s_bus():
    """``armctl sim-bus wx250s`` (the twin behind emulated servos): one arm that persists across commands."""
    process, port = start_sim_bus(config("wx250s"))
    yield port
    stop_process(process)


def test_home_joints_from_anywhere_on_a_persistent_arm(wx250s_bus: str) -> None:
    """The issue's row: jogging to the home *pose* may arrive on another IK branch; ``go home`` arrives at the home
    *joints*, from a Cartesian jog's end and from sleep."""
    on_bus = ("--backend", "dynamixel", "--port", wx250s_bus, "--json")
    arm = load("wx250s")
    assert go(config("wx250s"), "home", *on_bus)["success"]  # the first connect: the twin settles from power-up
    jog = run(
        "jog", config("wx250s"), "--to", "0.30", "0.10", "0.25", "--rpy", "0", "30", "0", "--path", "joint", *on_bus
    )
    assert jog.returncode == 0, jog.stderr
    assert np.abs(np.radians(json.loads(jog.stdout)["q_deg"]) - arm.home).max() > math.radians(10)
    home = go(config("wx250s"), "home", *on_bus)
    assert home["success"]
    np.testing.assert_allclose(np.radians(home["q_deg"]), arm.home, rtol=0, atol=REACHED)
    sleep = go(config("wx250s"), "sleep", *on_bus)
    np.testing.assert_allclose(np.radians(sleep["q_deg"]), named_pose(arm, "sleep"), rtol=0, atol=REACHED)
    home = go(config("wx250s"), "home", *on_bus)
    np.testing.assert_allclose(np.radians(home["q_deg"]), arm.home, rtol=0, atol=REACHED)
