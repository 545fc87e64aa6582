"""Several end-effector goals at once: round trips on the example rigs and on a tree whose arms share joints."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from armctl.rig.ik import solve_rig
from armctl.rig.kinematics import fk_end_effectors
from armctl.rig.rig_file import load_rig
from armctl.rig.tree import Rig
from tests.rig.sample_rigs import EXAMPLE_RIGS, write_nested


def _assert_round_trip(rig: Rig, goal_arms: list[str], seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = rng.uniform(rig.lower, rig.upper)
    goals = {name: fk_end_effectors(rig, truth)[name] for name in goal_arms}
    start = np.array(rig.home)
    result = solve_rig(rig, goals, q0=start, seed=seed)
    assert result.success, (result.pos_err, result.rot_err)
    assert rig.within_limits(result.q)
    reached = fk_end_effectors(rig, result.q)
    for name, goal in goals.items():
        n = rig.arm(name).arm.n
        np.testing.assert_allclose(reached[name][:3, 3], goal[:3, 3], atol=1e-5, err_msg=name)
        if n >= 6:  # the default task is the full pose for 6+ joints, position only below
            np.testing.assert_allclose(reached[name][:3, :3], goal[:3, :3], atol=1e-5, err_msg=name)
        assert result.pos_err[name] <= 1e-6
    for rig_arm in rig.arms:  # an arm with no goal and no goal's path through it does not move
        if rig_arm.name not in goals:
            s = rig.slices[rig_arm.name]
            np.testing.assert_array_equal(result.q[s], start[s])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_follower_goals_on_the_aloha_rig(seed: int) -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "aloha_bimanual"))
    _assert_round_trip(rig, ["left_follower", "right_follower"], seed)


@pytest.mark.parametrize("seed", range(6))
def test_all_four_goals_on_the_aloha_rig(seed: int) -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "aloha_bimanual"))
    _assert_round_trip(rig, list(rig.arm_names), seed)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_leader_and_follower_goals_on_the_koch_rig(seed: int) -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "koch_leader_follower"))
    _assert_round_trip(rig, ["leader", "follower"], seed)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shared_joints_are_solved_jointly(tmp_path: Path, seed: int) -> None:
    rig = load_rig(write_nested(tmp_path))  # small rides on big's link B: big's A and B are on both paths
    _assert_round_trip(rig, ["big", "small"], seed)


def test_an_unreachable_goal_is_a_result_within_limits() -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "koch_leader_follower"))
    far = np.eye(4)
    far[:3, 3] = (5.0, 0.0, 0.75)
    reachable = fk_end_effectors(rig, rig.home)["leader"]
    result = solve_rig(rig, {"follower": far, "leader": reachable}, seed=0, max_searches=3)
    assert not result.success
    assert result.pos_err["follower"] > 4.0
    assert result.pos_err["leader"] < 1e-6
    assert rig.within_limits(result.q)


def test_weights_select_the_task_components() -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "aloha_bimanual"))
    truth = np.random.default_rng(4).uniform(rig.lower, rig.upper)
    goal = fk_end_effectors(rig, truth)["left_follower"].copy()
    goal[:3, :3] = np.eye(3)  # an orientation it need not reach: position only
    result = solve_rig(rig, {"left_follower": goal}, weights={"left_follower": [1, 1, 1, 0, 0, 0]}, seed=0)
    assert result.success and result.rot_err["left_follower"] == 0.0
    np.testing.assert_allclose(fk_end_effectors(rig, result.q)["left_follower"][:3, 3], goal[:3, 3], atol=1e-5)


@pytest.mark.parametrize(
    ("goals", "weights", "words"),
    [
        ({}, None, "no goals"),
        ({"nobody": np.eye(4)}, None, "'nobody'"),
        ({"leader": np.eye(3)}, None, "(4, 4)"),
        ({"leader": np.full((4, 4), np.nan)}, None, "finite"),
        ({"leader": np.eye(4)}, {"leader": [0, 0, 0, 0, 0, 0]}, "not all 0"),
        ({"leader": np.eye(4)}, {"follower": [1, 1, 1, 0, 0, 0]}, "'follower'"),
    ],
)
def test_bad_goals_are_refused(goals: dict, weights: dict | None, words: str) -> None:
    rig = load_rig(next(p for p in EXAMPLE_RIGS if p.stem == "koch_leader_follower"))
    with pytest.raises(ValueError, match=re.escape(words)):
        solve_rig(rig, goals, weights=weights)
