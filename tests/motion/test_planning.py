"""armctl.motion.planning: what a plan refuses, and the advice it gives (as a hint, never as a CLI flag)."""

from __future__ import annotations

import numpy as np
import pytest

from armctl.errors import PlanningError
from armctl.motion.planning import JOINT_PATH_HINT, goal_joints, joint_move, line_move
from tests.helpers import load

ARM = load("wx250s")
POSITION_ONLY = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]


def test_a_line_into_a_joint_limit_is_refused_naming_the_joint_with_the_hint_and_a_joint_move_gets_there() -> None:
    arm = load("open_manipulator_x")
    goal = arm.fk(arm.home)
    goal[:3, 3] = [0.0, 0.0, 0.1]  # above the base: reachable, but the straight line bends joint2 past its limit
    with pytest.raises(
        PlanningError, match=r"runs into a joint limit at \d+% of the way.*joint2 is at its lower limit"
    ):
        line_move(arm, arm.home, goal, dt=0.01, mask=POSITION_ONLY)
    with pytest.raises(PlanningError) as info:
        line_move(arm, arm.home, goal, dt=0.01, mask=POSITION_ONLY)
    assert info.value.hint == JOINT_PATH_HINT and "--" not in str(info.value)
    q_goal = goal_joints(arm, goal, arm.home, POSITION_ONLY).q
    plan = joint_move(arm, arm.home, q_goal, dt=0.01)
    assert np.abs(arm.fk(plan.q[-1])[:3, 3] - goal[:3, 3]).max() < 1e-6


def test_a_line_over_the_waist_axis_is_followed_with_the_tool_on_the_line() -> None:
    goal = ARM.fk(ARM.home)
    goal[:3, 3] = [-0.3, 0.0, 0.25]  # behind the base: the line crosses the waist axis (a singularity)
    plan = line_move(ARM, ARM.home, goal, dt=0.01, mask=POSITION_ONLY)
    T = ARM.fk(plan.q)
    assert np.abs(T[:, 1, 3]).max() <= 1e-3 and np.abs(T[:, 2, 3] - 0.25).max() <= 1e-3 + abs(0.36065 - 0.25)
    assert plan.deviation <= 1e-3
    assert np.abs(ARM.fk(plan.q[-1])[:3, 3] - goal[:3, 3]).max() < 1e-6


def test_goal_joints_names_the_closest_pose_when_the_goal_is_out_of_reach() -> None:
    goal = ARM.fk(ARM.home)
    goal[:3, 3] = [1.5, 0.0, 0.2]
    with pytest.raises(PlanningError, match=r"goal \(1500.0, 0.0, 200.0\) mm is not reachable .* closest pose") as info:
        goal_joints(ARM, goal, ARM.home, None)
    assert info.value.hint is None
