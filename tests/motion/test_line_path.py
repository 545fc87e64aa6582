"""Straight lines from and through singular configurations (issue 12, item 1): hand-derived singularities, the
tool's deviation from the line checked by FK on every sample, unfolds named, and refusals with the true reason."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from armctl.errors import PlanningError
from armctl.model.arm import Arm
from armctl.motion.line_path import DEVIATION_LIMIT, ROTATION_LIMIT
from armctl.motion.planning import LinePlan, line_move, relative_goal
from armctl.transforms import pose, rotation_angle
from tests.helpers import load

POSITION_ONLY = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (N,) of points p (N, 3) from the segment a–b, by projection (independent of the planner's s)."""
    ab = b - a
    u = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=1)


def _check_on_line(arm: Arm, plan: LinePlan, start: np.ndarray, goal: np.ndarray, mask: np.ndarray) -> None:
    """Every sample's tool within 1 mm of the segment (FK), the reported deviations within the bounds and not
    below the true one, the joints within limits, the goal reached."""
    T = arm.fk(plan.q)
    distance = _segment_distance(T[:, :3, 3], start[:3, 3], goal[:3, 3])
    assert distance.max() <= DEVIATION_LIMIT + 1e-12
    assert plan.deviation >= distance.max() - 1e-9  # the reported deviation is at least the true one
    assert plan.deviation <= DEVIATION_LIMIT and plan.rotation_deviation <= ROTATION_LIMIT
    assert np.all(arm.within_limits(plan.q))
    assert np.linalg.norm(T[-1, :3, 3] - goal[:3, 3]) < 1e-5
    if mask[3:].any():
        assert rotation_angle(goal[:3, :3] @ T[-1, :3, :3].T) < 1e-5


def test_the_hand_derived_singularities_of_the_homes() -> None:
    wx = load("wx250s")
    J = wx.jacobian(wx.home)
    # forearm_roll and wrist_rotate turn about the same line (the forearm, through the tool): equal columns
    assert np.allclose(J[:, 3], J[:, 5], atol=1e-12) and np.linalg.matrix_rank(J, tol=1e-9) == 5
    planar = load("planar_2link")
    J2 = planar.jacobian(planar.home)[:2]
    # stretched along x: both joints move the tool along y only, [[0, 0], [l1 + l2, l2]]
    assert np.allclose(J2, [[0.0, 0.0], [2.0, 1.0]], atol=1e-12)


def test_the_readme_job_plans_as_a_line_from_the_singular_home_naming_the_unfold() -> None:
    arm = load("wx250s")
    goal = pose([0.30, 0.10, 0.25], np.radians([0.0, 30.0, 0.0]))
    plan = line_move(arm, arm.home, goal, dt=0.01, mask=np.ones(6))
    _check_on_line(arm, plan, arm.fk(arm.home), goal, np.ones(6))
    assert plan.unfolds and plan.unfolds[0].s < 0.05
    assert any("unfolded" in note and "forearm_roll" in note for note in plan.notes())


def test_coarse_sampling_is_no_reason_to_refuse() -> None:
    arm = load("wx250s")
    goal = pose([0.30, 0.10, 0.25], np.radians([0.0, 30.0, 0.0]))
    plan = line_move(arm, arm.home, goal, dt=0.2, mask=np.ones(6))  # 5 Hz
    _check_on_line(arm, plan, arm.fk(arm.home), goal, np.ones(6))


@pytest.mark.parametrize(
    ("config", "translation", "rotation_deg"),
    [
        ("wx250s", [0.0, 0.0, 0.0], [0.0, 0.0, 30.0]),  # yaw about the tool point: the missing direction at home
        ("planar_2link", [-0.3, 0.0, 0.0], [0.0, 0.0, 0.0]),  # retracting the stretched arm
        ("textbook_ball_socket", [0.0, 0.0, -0.1], [0.0, 0.0, 0.0]),
        ("textbook_ball_socket", [-0.05, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ],
)
def test_relative_lines_from_singular_homes_plan_within_the_deviation_bound(
    config: str, translation: list[float], rotation_deg: list[float]
) -> None:
    arm = load(config)
    start = arm.fk(arm.home)
    goal, mask = relative_goal(arm, start, translation, np.radians(rotation_deg))
    plan = line_move(arm, arm.home, goal, dt=0.01, mask=mask)
    _check_on_line(arm, plan, start, goal, mask)


def test_the_retracting_planar_arm_folds_as_the_two_link_solution_says() -> None:
    arm = load("planar_2link")
    goal, mask = relative_goal(arm, arm.fk(arm.home), [-0.3, 0.0, 0.0], [0.0, 0.0, 0.0])
    q = line_move(arm, arm.home, goal, dt=0.01, mask=mask).q[-1]
    # at x = 1.7 on the x axis, l1 = l2 = 1: cos q2 = (1.7² − 2) / 2, q1 = −q2 / 2
    q2 = math.acos((1.7**2 - 2.0) / 2.0)
    assert abs(abs(q[1]) - q2) < 1e-5 and abs(q[0] + q[1] / 2.0) < 1e-5


def test_a_line_through_the_hole_of_an_annular_workspace_is_the_workspace_edge() -> None:
    planar = load("planar_2link")
    # a forearm half as long: the tool cannot come within 0.5 m of the shoulder
    arm = dataclasses.replace(planar, joints=(planar.joints[0], dataclasses.replace(planar.joints[1], a=0.5)))
    q0 = arm.ik(pose([1.2, 0.3, 0.0]), mask=POSITION_ONLY, seed=0).q
    goal = pose([-1.2, 0.3, 0.0])  # reachable, but the line between passes 0.3 m from the shoulder
    assert arm.ik(goal, q0=q0, mask=POSITION_ONLY, seed=0).success
    with pytest.raises(PlanningError, match=r"leaves the reachable workspace at \d+% of the way") as info:
        line_move(arm, q0, goal, dt=0.01, mask=POSITION_ONLY)
    assert "singular" not in str(info.value)


def test_a_line_into_a_prismatic_joints_limit_names_it_in_mm() -> None:
    """Planar x, y slides and a turning θ (tests/data/planar_xy_theta.toml), the tool 0.2 m out along θ: its
    yaw turning 150° → 30° at y = −150 mm puts joint y = −150 − 200·sin(yaw) mm at −250 mm at both ends (both
    reachable) but past its −300 mm limit at yaw 90°, so the line runs into y's limit, said in mm."""
    import armctl
    from tests.helpers import ROOT

    planar = armctl.load_arm(ROOT / "tests" / "data" / "planar_xy_theta.toml")
    mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 1.0])
    start = planar.ik(pose([0.0, -0.15, 0.0], [0.0, 0.0, math.radians(150.0)]), mask=mask, seed=0)
    assert start.success and start.q[1] == pytest.approx(-0.25)
    goal = pose([0.05, -0.15, 0.0], [0.0, 0.0, math.radians(30.0)])
    with pytest.raises(PlanningError, match="runs into a joint limit") as caught:
        line_move(planar, start.q, goal, dt=0.01, mask=mask)
    assert "y is at its lower limit (-300.0 mm) (the line needs more)" in str(caught.value)


def test_an_unfold_says_each_joints_move_in_its_unit() -> None:
    from armctl.motion.line_path import Unfold

    unfold = Unfold(0.5, ("x", "theta"), (0.012, math.radians(-30.0)), 0.0004, 0.0, (True, False))
    assert unfold.describe() == "unfolded at 50% of the way (x +12 mm, theta -30 deg), the tool within 0.40 mm"
    assert "(waist +30 deg)" in Unfold(0.5, ("waist",), (math.radians(30.0),), 0.0004, 0.0).describe()
