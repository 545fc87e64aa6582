"""armctl.edit.notices: which ends of a path an edit moves (checked against the closed-form two-link inverse), and
which grid steps lay their grid on a plane the path does not define."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armctl.edit.deformation_file import LINE_WIDTH, parse_deformation
from armctl.edit.notices import END_TOLERANCE, assumed_planes, moved_ends
from armctl.edit.path_edit import edit_trajectory, tool_poses, warp_edit
from armctl.motion.trajectory import Trajectory
from tests.helpers import load

GRID = {"grid": {"divisions": [2, 2], "margin": 0.02, "move": [{"index": [1, 1], "by": [0.0, 0.0, 0.005]}]}}


def two_link_arc(n: int = 41) -> Trajectory:
    """planar_2link (L1 = L2 = 1 m) from (30°, 60°) to (40°, 50°) in 0.8 s: slow, well inside its limits."""
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, n))  # at rest at both ends
    q = np.radians([30.0, 60.0]) + np.outer(s, np.radians([10.0, -10.0]))
    return Trajectory(np.linspace(0.0, 0.8, n), q)


def two_link_inverse(x: float, y: float) -> np.ndarray:
    """The elbow-up (q2 > 0) closed-form inverse of the unit two-link arm: q2 = acos((x² + y² − 2)/2)."""
    q2 = math.acos((x * x + y * y - 2.0) / 2.0)
    return np.array([math.atan2(y, x) - math.atan2(math.sin(q2), 1.0 + math.cos(q2)), q2])


@pytest.mark.parametrize(("index", "end"), [(0, "first"), (40, "last")])
def test_a_warp_of_an_end_moves_it_by_the_drag_and_the_joints_as_the_closed_form_inverse(index: int, end: str) -> None:
    arm, traj = load("planar_2link"), two_link_arc()
    by = np.array([0.004, -0.003, 0.0])  # 5 mm in the arm's plane
    result = edit_trajectory(arm, traj, warp_edit(index, by, neighbours=5), orientation="keep")
    (move,) = moved_ends(arm, traj, result)
    assert (move.end, move.index) == (end, index)
    assert move.moved_m == pytest.approx(0.005, abs=1e-7)  # S(0) = 1: the dragged sample moves by the whole drag
    # hand: the tool point of the original joints, moved by `by`, solved in closed form
    q = traj.q[index]
    x = math.cos(q[0]) + math.cos(q[0] + q[1]) + by[0]
    y = math.sin(q[0]) + math.sin(q[0] + q[1]) + by[1]
    dq = two_link_inverse(x, y) - q
    j = int(np.argmax(np.abs(dq)))
    assert (move.joint, move.joint_name) == (j, arm.joints[j].name)
    assert move.joint_change == pytest.approx(dq[j], abs=1e-6)


def test_an_edit_that_keeps_the_ends_moves_none() -> None:
    arm, traj = load("planar_2link"), two_link_arc()
    # the middle sample dragged 5 mm, 10 neighbours each side: samples 10..30 move, the ends 20 samples away do not
    middle = edit_trajectory(arm, traj, warp_edit(20, [0.0, 0.005, 0.0], neighbours=10), orientation="keep")
    assert middle.max_change_m == pytest.approx(0.005, abs=1e-7)
    assert moved_ends(arm, traj, middle) == ()
    zero = edit_trajectory(arm, traj, warp_edit(0, [0.0, 0.0, 0.0]), orientation="keep")
    assert moved_ends(arm, traj, zero) == ()


def test_the_tolerance_separates_a_moved_end_from_round_trip_error() -> None:
    arm, traj = load("planar_2link"), two_link_arc()
    below = edit_trajectory(arm, traj, warp_edit(0, [0.5 * END_TOLERANCE, 0.0, 0.0], neighbours=3), orientation="keep")
    assert below.changes_m[0] == pytest.approx(0.5 * END_TOLERANCE, abs=1e-9)
    assert moved_ends(arm, traj, below) == ()
    above = edit_trajectory(arm, traj, warp_edit(0, [2.0 * END_TOLERANCE, 0.0, 0.0], neighbours=3), orientation="keep")
    assert [m.end for m in moved_ends(arm, traj, above)] == ["first"]


def line_poses(n: int = 51, sag: float = 3e-5) -> np.ndarray:
    """Tool poses on a 50 mm line along x with a sag of ``sag`` m in z (a jog's path, as recorded)."""
    x = np.linspace(0.45, 0.50, n)
    P = np.tile(np.eye(4), (n, 1, 1))
    P[:, 0, 3], P[:, 2, 3] = x, 0.36 - sag * (1.0 - ((x - 0.475) / 0.025) ** 2)
    return P


def test_a_grid_on_a_nearly_straight_path_is_reported_with_its_extents() -> None:
    grid = parse_deformation(GRID, "g.toml")
    times = np.linspace(0.0, 1.0, 51)
    (found,) = assumed_planes([grid], line_poses(), times, "keep")
    assert found.step == 0 and found.fit.shape == "line" and found.fit.rule == "best fit"
    # the parabola is symmetric in x: its principal axes are x, then z; length 50 mm, width = the sag
    assert found.fit.length_m == pytest.approx(0.05, abs=1e-12)
    assert found.fit.width_m == pytest.approx(3e-5, abs=1e-12)
    assert abs(found.fit.normal[1]) == pytest.approx(1.0)  # the plane the sag fits: vertical, normal ±y
    # a sag of 2 mm is a shape, not noise: no notice
    assert assumed_planes([grid], line_poses(sag=2 * LINE_WIDTH), times, "keep") == ()


def test_each_grid_sees_the_path_the_steps_before_it_made() -> None:
    grid = parse_deformation(GRID, "g.toml")
    poses, times = line_poses(), np.linspace(0.0, 1.0, 51)
    bend = warp_edit(25, [0.0, 0.02, 0.0], neighbours=25)  # the line bent into an arch 20 mm wide in the xy plane
    assert [f.step for f in assumed_planes([grid, bend, grid], poses, times, "keep")] == [0]
    assert assumed_planes([bend, grid], poses, times, "keep") == ()


def test_a_grid_on_a_point_is_a_point() -> None:
    arm, traj = load("planar_2link"), Trajectory(np.array([0.0, 0.5]), np.radians([[30.0, 60.0], [30.0, 60.0]]))
    (found,) = assumed_planes([parse_deformation(GRID, "g.toml")], tool_poses(arm, traj), traj.t, "rotate")
    assert (
        found.fit.shape == "point" and found.fit.rule == "nearest +z" and found.fit.normal == pytest.approx([0, 0, 1])
    )
