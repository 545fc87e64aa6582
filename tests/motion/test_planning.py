"""armctl.motion.planning: what a plan refuses, and the advice it gives (as a hint, never as a CLI flag)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armctl.errors import PlanningError
from armctl.motion.planning import JOINT_PATH_HINT, goal_joints, joint_move, line_move, relative_goal, task_goal
from armctl.transforms import rpy_from_matrix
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


# --------------------------------------------------------------------- goals in the arm's own task


def test_a_pitch_goal_on_the_om_x_is_exactly_reachable_and_a_rounded_rpy_is_reported_not_failed() -> None:
    arm = load("open_manipulator_x")
    goal, mask, notes = task_goal(arm, [0.2, 0.05, 0.15], pitch=math.radians(30.0))
    assert notes == [] and np.all(mask == 1.0)
    plan = line_move(arm, arm.home, goal, dt=0.01, mask=mask)
    T = arm.fk(plan.q[-1])
    np.testing.assert_allclose(T[:3, 3], [0.2, 0.05, 0.15], atol=1e-6)
    # rpy's pitch, the yaw pointing the arm's plane at the goal from the waist axis at (12, 0) mm
    np.testing.assert_allclose(
        rpy_from_matrix(T[:3, :3]), [0.0, math.radians(30), math.atan2(0.05, 0.2 - 0.012)], atol=1e-6
    )
    # a yaw 0.003 deg off (or any other) is the position's to set: reported, and the same goal planned
    rounded, _, notes = task_goal(arm, [0.2, 0.05, 0.15], np.radians([0.0, 30.0, 0.003]))
    assert any("yaw follows the position" in n for n in notes)
    np.testing.assert_allclose(rounded, goal, atol=1e-12)


def test_position_only_moves_of_the_om_x_keep_the_pitch() -> None:
    arm = load("open_manipulator_x")
    start = np.radians([0.0, -20.0, 10.0, 35.0])  # pitched 25 deg down
    current = arm.fk(start)
    goal, mask = relative_goal(arm, current, [-0.05, 0.04, -0.03], [0.0, 0.0, 0.0])
    plan = line_move(arm, start, goal, dt=0.01, mask=mask)
    pitch = plan.q[:, 1] + plan.q[:, 2] + plan.q[:, 3]  # the tool's pitch at every sample (hand-derived)
    assert np.abs(pitch - math.radians(25.0)).max() < math.radians(1.0)
    assert abs(pitch[-1] - math.radians(25.0)) < 1e-6
    with pytest.raises(PlanningError, match="cannot roll or yaw"):
        relative_goal(arm, current, [0.0, 0.0, 0.0], [0.0, 0.0, 0.1])


def test_orientation_the_arm_cannot_control_is_named_and_dropped() -> None:
    planar = load("planar_2link")
    goal, mask, notes = task_goal(planar, [1.0, 1.0, 0.0], np.radians([10.0, 0.0, 20.0]))
    assert np.all(mask == [1, 1, 1, 0, 0, 0]) and notes and "x, y" in notes[0]
    wx = load("wx250s")
    assert task_goal(wx, [0.3, 0.1, 0.25], np.radians([0, 30, 0]))[2] == []


def test_a_slide_measured_past_its_limit_is_named_in_mm() -> None:
    rail = load("linear_rail")  # 0 … 1000 mm
    with pytest.raises(PlanningError) as info:
        joint_move(rail, np.array([1.05]), np.array([0.5]), dt=0.01)  # measured 50 mm past the end
    assert str(info.value) == "carriage is 50.0 mm beyond its limit: bring it back within [0.0, 1000.0] mm first"


def test_a_revolute_joint_measured_past_its_limit_is_named_in_degrees_as_before() -> None:
    arm = load("wx250s")
    q = arm.home.copy()
    q[2] = arm.upper[2] + math.radians(5.0)
    with pytest.raises(PlanningError) as info:
        joint_move(arm, q, arm.home, dt=0.01)
    assert str(info.value) == (
        f"elbow is 5.0 deg beyond its limit: bring it back within [{math.degrees(arm.lower[2]):.1f}, "
        f"{math.degrees(arm.upper[2]):.1f}] deg first"
    )


def test_a_plan_starts_at_a_limit_1_deg_or_1_mm_beyond_it() -> None:
    """START_TOLERANCE is 1 deg, 1 mm on a prismatic joint (unscaled, a slide 17 mm beyond its limit started
    a plan): the rail's carriage 0.9 mm beyond starts at 1000 mm, 2.5 mm beyond is refused in mm; the waist
    1.5 deg beyond is refused in degrees."""
    from armctl.motion.planning import start_within_limits

    rail = load("linear_rail")
    assert start_within_limits(rail, [1.0009]).tolist() == [1.0]
    with pytest.raises(PlanningError) as caught:
        start_within_limits(rail, [1.0025])
    assert str(caught.value) == "carriage is 2.5 mm beyond its limit: bring it back within [0.0, 1000.0] mm first"
    q = ARM.home.copy()
    q[0] = ARM.upper[0] + math.radians(0.9)
    assert start_within_limits(ARM, q)[0] == ARM.upper[0]
    q[0] = ARM.upper[0] + math.radians(1.5)
    with pytest.raises(PlanningError) as caught:
        start_within_limits(ARM, q)
    low, high = math.degrees(ARM.lower[0]), math.degrees(ARM.upper[0])
    assert (
        str(caught.value)
        == f"waist is 1.5 deg beyond its limit: bring it back within [{low:.1f}, {high:.1f}] deg first"
    )
