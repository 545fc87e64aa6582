"""armctl.motion.collision: the twin's capsules, their distance function against brute force, and the workspace
(table, base keep-out, boxes, self-collision) refusing plans before anything moves (issue 12, item 4)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import armctl
from armctl.dynamics.bodies import bodies, body_poses
from armctl.errors import PlanningError
from armctl.model.workspace import KeepOutBox, Workspace
from armctl.motion.collision import capsules, link_radius, segment_distance, workspace_violation
from armctl.motion.planning import goal_joints, joint_move, line_move
from armctl.transforms import pose
from armctl.twin import geometry
from tests.helpers import CONFIGS as CONFIG_PATHS
from tests.helpers import ROOT, load

CONFIGS = ["wx250s", "open_manipulator_x", "planar_2link", "textbook_ball_socket", "textbook_planar_abc", "linear_rail"]
POSITION_ONLY = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", CONFIGS)
def test_the_capsules_are_the_twins_links(name: str) -> None:
    arm = load(name)
    assert link_radius(arm) == geometry.link_radius(arm)
    _, chain = bodies(arm)
    rng = np.random.default_rng(1)
    for q in arm.random_q(rng, 20):
        twin = [b.path @ T[:3, :3].T + T[:3, 3] for b, T in zip(chain, body_poses(arm, q))]
        for mine, theirs in zip(capsules(arm, q), twin):
            np.testing.assert_allclose(mine, theirs, atol=1e-12)
    tip = capsules(arm, arm.home)[-1][-1]
    np.testing.assert_allclose(tip, arm.fk(arm.home)[:3, 3], atol=1e-12)  # the last capsule ends at the tool


def test_a_prismatic_joints_capsules_slide_with_it() -> None:
    """The planar x, y, θ arm (two prismatic joints, then a revolute one): every capsule moves with the slides as
    the twin's links do, and the last one ends at the tool."""
    arm = armctl.load_arm(ROOT / "tests" / "data" / "planar_xy_theta.toml")
    _, chain = bodies(arm)
    for q in arm.random_q(np.random.default_rng(2), 20):
        twin = [b.path @ T[:3, :3].T + T[:3, 3] for b, T in zip(chain, body_poses(arm, q))]
        for mine, theirs in zip(capsules(arm, q), twin):
            np.testing.assert_allclose(mine, theirs, atol=1e-12)
        np.testing.assert_allclose(capsules(arm, q)[-1][-1], arm.fk(q)[:3, 3], atol=1e-12)


def _brute_force(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray, k: int = 801) -> float:
    u = np.linspace(0.0, 1.0, k)
    a = p0 + u[:, None] * (p1 - p0)
    b = q0 + u[:, None] * (q1 - q0)
    return float(np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)))


def test_segment_distance_against_a_brute_force_sampled_distance() -> None:
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(4, 3)) for _ in range(60)]
    cases.append(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float))  # parallel
    cases.append(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float))  # collinear, apart
    cases.append(np.array([[0, 0, 0], [0, 0, 0], [1, 1, 1], [2, 0, 1]], dtype=float))  # a point and a segment
    cases.append(np.array([[0, 0, 0], [2, 0, 0], [1, -1, 0.5], [1, 1, 0.5]], dtype=float))  # crossing, 0.5 apart
    for p0, p1, q0, q1 in cases:
        exact = segment_distance(p0, p1, q0, q1)
        sampled = _brute_force(p0, p1, q0, q1)
        # sampling every 1/800 of each segment overestimates by at most half a step of each
        step = (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / 800.0
        assert exact <= sampled + 1e-12 and sampled - exact <= step
    assert segment_distance([0, 0, 0], [2, 0, 0], [1, -1, 0.5], [1, 1, 0.5]) == pytest.approx(0.5)


def test_the_homes_are_inside_their_workspaces() -> None:
    for name in CONFIGS:
        arm = load(name)
        assert workspace_violation(arm, arm.home) is None, name


def test_the_real_arms_stand_on_a_table_at_their_base() -> None:
    for name in ("wx250s", "open_manipulator_x"):
        ws = load(name).workspace
        assert ws.table_z == 0.0 and ws.base_radius > 0.0 and ws.base_height > 0.0
    assert load("open_manipulator_x").workspace.self_collision and not load("wx250s").workspace.self_collision


def test_every_named_pose_of_every_shipped_arm_is_inside_its_workspace() -> None:
    from armctl.model.poses import named_pose

    for path in CONFIG_PATHS:
        arm = armctl.load_arm(path)
        for name in ("home", *arm.poses):
            assert workspace_violation(arm, named_pose(arm, name)) is None, (arm.name, name)


@pytest.mark.parametrize(
    ("xyz", "reason"),
    [((0.3, 0.1, -0.05), r"tool .* into the table"), ((0.0, 0.0, 0.05), r"tool .* keep-out around the base")],
)
def test_plans_into_the_table_or_the_base_are_refused_with_the_first_offending_sample(
    xyz: tuple[float, float, float], reason: str
) -> None:
    arm = load("wx250s")
    goal = pose(xyz)
    for plan in (
        lambda: line_move(arm, arm.home, goal, dt=0.01, mask=POSITION_ONLY),
        lambda: joint_move(arm, arm.home, goal_joints(arm, goal, arm.home, POSITION_ONLY).q, dt=0.01),
    ):
        with pytest.raises(PlanningError, match=r"leaves the workspace at sample (\d+) of \d+ .*" + reason) as info:
            plan()
        k = int(str(info.value).split("sample ")[1].split(" ")[0])
        assert k > 0


def test_the_first_offending_sample_is_the_first() -> None:
    arm = load("wx250s")
    goal = pose([0.3, 0.1, -0.05])
    q_goal = goal_joints(arm, goal, arm.home, POSITION_ONLY).q
    free = dataclasses.replace(arm, workspace=Workspace())
    plan = joint_move(free, arm.home, q_goal, dt=0.01)  # no workspace: planned
    bad = [k for k, q in enumerate(plan.q) if workspace_violation(arm, q) is not None]
    with pytest.raises(PlanningError, match=rf"at sample {bad[0]} of {len(plan)} "):
        joint_move(arm, arm.home, q_goal, dt=0.01)
    # and the sample before it is clear of the table by FK: the capsule's lowest point above z = 0
    lowest = min(float(c[:, 2].min()) for c in capsules(arm, plan.q[bad[0] - 1])[1:])
    assert lowest - link_radius(arm) >= 0.0


def test_a_keep_out_box_and_self_collision() -> None:
    arm = load("wx250s")
    tool = arm.fk(arm.home)[:3, 3]
    boxed = dataclasses.replace(
        arm, workspace=Workspace(boxes=(KeepOutBox("fixture", tool + [0.02, -0.05, -0.05], tool + [0.1, 0.05, 0.05]),))
    )
    assert "keep-out box 'fixture'" in (workspace_violation(boxed, arm.home) or "")
    folded = arm.home.copy()
    folded[4] = math.radians(123.0)  # the wrist folded fully back
    folded[2] = math.radians(92.0)
    why = workspace_violation(dataclasses.replace(arm, workspace=Workspace(self_collision=True)), folded)
    assert why is not None and "collide" in why
    assert workspace_violation(dataclasses.replace(arm, workspace=Workspace(self_collision=False)), folded) is None
