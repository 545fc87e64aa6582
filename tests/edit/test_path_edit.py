"""armctl.edit.path_edit: deform a trajectory's tool path, re-solve it by IK sample by sample, validate it for replay."""

from __future__ import annotations

import math

import numpy as np
import pytest

import armctl
from armctl.deform import Lattice
from armctl.edit.path_edit import control_period, edit_trajectory, gate_dry_run, tool_poses, warp_edit
from armctl.errors import PlanningError, UnreachableError
from armctl.motion import planning
from armctl.motion.conditioning import AUTO_RETIME, condition
from armctl.motion.trajectory import RETIME_HINT, Trajectory, check_limits, retime_factor
from armctl.transforms import matrix_from_rotvec, rotvec_from_matrix
from tests.helpers import load

ARMS = ["wx250s", "open_manipulator_x"]
# a start away from the wrist singularity of the wx250s home pose, and a line from it
START = {"wx250s": [20, -10, 15, 10, 20, 5], "open_manipulator_x": [10, -10, 10, 20]}
LINE = {"wx250s": [-0.05, 0.12, -0.04], "open_manipulator_x": [-0.04, 0.10, -0.03]}


def plan(name: str, speed: float = 0.5) -> tuple[armctl.Arm, Trajectory]:
    """A straight-line move planned by armctl.motion.planning, 100 Hz."""
    arm = load(name)
    q0 = np.clip(arm.home + np.radians(START[name]), arm.lower, arm.upper)
    goal = arm.fk(q0)
    goal[:3, 3] += LINE[name]
    return arm, planning.line_move(arm, q0, goal, dt=0.01, speed=speed)


def rotation_angles(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angle (N,) rad between the rotations of poses A and B (N, 4, 4)."""
    return np.linalg.norm(rotvec_from_matrix(A[:, :3, :3] @ np.swapaxes(B[:, :3, :3], -1, -2)), axis=-1)


@pytest.mark.parametrize("name", ARMS)
def test_the_identity_edit_gives_back_the_original(name: str) -> None:
    arm, traj = plan(name)
    result = edit_trajectory(arm, traj, lambda poses, times, orientation: poses)
    assert np.abs(result.trajectory.q - traj.q).max() < 1e-6
    assert np.array_equal(result.trajectory.t, traj.t)
    assert np.abs(result.achieved_poses - tool_poses(arm, traj)).max() < 1e-9
    assert result.max_change_m < 1e-9 and result.max_residual_m < 1e-9 and result.retime_factor == 1.0


@pytest.mark.parametrize("name", ARMS)
def test_a_translation_lattice_moves_every_tool_point_by_the_shift(name: str) -> None:
    arm, traj = plan(name)
    before = tool_poses(arm, traj)
    shift = np.array([0.0, 0.0, 0.02])
    lattice = Lattice.around(before[:, :3, 3], (2, 2, 2), margin=0.03).affine(np.eye(3), shift)
    result = edit_trajectory(arm, traj, lattice, orientation="keep")
    moved = result.achieved_poses[:, :3, 3] - before[:, :3, 3]
    assert np.abs(moved - shift).max() < 1e-6
    assert result.max_change_m == pytest.approx(0.02, abs=1e-6)
    if arm.n >= 6:  # the full pose is imposed: the orientation is kept too
        assert rotation_angles(result.achieved_poses, before).max() < 1e-6
        assert result.max_rotation_residual_rad is not None and result.max_rotation_residual_rad < 1e-6
    else:  # position only (default_mask): no orientation residual to report
        assert result.max_rotation_residual_rad is None
    assert np.abs(result.target_poses[:, :3, 3] - (before[:, :3, 3] + shift)).max() < 1e-12


def test_rotate_turns_the_tool_with_the_lattice_and_keep_does_not() -> None:
    arm, traj = plan("wx250s")
    before = tool_poses(arm, traj)
    p = before[:, :3, 3]
    centre = np.array([*p[:, :2].mean(axis=0), 0.0])  # a vertical axis through the path's centroid
    Rz = matrix_from_rotvec([0.0, 0.0, math.radians(10.0)])
    lattice = Lattice.around(p, (1, 1, 1), margin=0.03).affine(Rz, centre - Rz @ centre)
    expected = (p - centre) @ Rz.T + centre
    rotated = edit_trajectory(arm, traj, lattice, orientation="rotate", retime=True)
    kept = edit_trajectory(arm, traj, lattice, orientation="keep", retime=True)
    for result in (rotated, kept):
        assert np.abs(result.achieved_poses[:, :3, 3] - expected).max() < 1e-6
    turned = before.copy()
    turned[:, :3, :3] = Rz @ before[:, :3, :3]
    assert rotation_angles(rotated.achieved_poses, turned).max() < 1e-6
    assert rotation_angles(kept.achieved_poses, before).max() < 1e-6
    assert rotation_angles(rotated.achieved_poses, kept.achieved_poses) == pytest.approx(math.radians(10.0), abs=1e-6)


@pytest.mark.parametrize("name", ARMS)
def test_an_attenuated_warp_moves_its_sample_by_delta_and_leaves_the_far_ones(name: str) -> None:
    arm, traj = plan(name)
    before = tool_poses(arm, traj)[:, :3, 3]
    i, n, delta = len(traj) // 2, 12, np.array([0.0, 0.01, 0.015])
    result = edit_trajectory(arm, traj, warp_edit(i, delta, n, 1.0), retime=True)
    moved = result.achieved_poses[:, :3, 3] - before
    assert np.abs(moved[i] - delta).max() < 1e-6
    far = np.abs(np.arange(len(traj)) - i) > n
    assert np.abs(moved[far]).max() < 1e-6
    near = ~far
    assert np.all(np.linalg.norm(moved[near], axis=1) > 0.0)
    assert result.max_change_index == i and result.max_change_m == pytest.approx(np.linalg.norm(delta), abs=1e-6)
    if arm.n >= 6:  # the warp keeps every orientation
        assert rotation_angles(result.achieved_poses, tool_poses(arm, traj)).max() < 1e-6


def test_samples_pushed_out_of_reach_are_all_listed() -> None:
    arm, traj = plan("wx250s")
    i, n = len(traj) // 2, 5
    with pytest.raises(UnreachableError) as caught:
        edit_trajectory(arm, traj, warp_edit(i, [1.0, 0.0, 0.0], n, 0.0), retime=True)
    err = caught.value
    assert isinstance(err, PlanningError)
    indices = [f.index for f in err.failures]
    unreachable = [f.index for f in err.failures if f.kind == "unreachable"]
    assert i in unreachable and len(unreachable) >= 5 and set(unreachable) <= set(range(i - n, i + n + 1))
    # the step into the warp and the step back out of it (each 1/6 m) are jumps, not just unreachable samples
    assert indices == sorted(indices) and set(indices) <= set(range(i - n, i + n + 2))
    message = str(err)
    assert f"{len(indices)} of {len(traj)} samples" in message
    first = err.failures[0]
    assert f"sample {first.index} at t = {traj.t[first.index]:.3f} s" in message and "mm" in message


def test_a_warp_that_is_too_fast_is_refused_naming_the_factor_retiming_then_applies() -> None:
    arm, traj = plan("wx250s", speed=1.0)  # timed at the joint limits
    edit = warp_edit(len(traj) // 2, [0.0, 0.0, 0.06], 8, 0.0)
    with pytest.raises(PlanningError, match=r"too fast for the joint limits: re-timing would slow it") as caught:
        edit_trajectory(arm, traj, edit)
    assert caught.value.hint == RETIME_HINT and "--" not in str(caught.value)
    promised = float(str(caught.value).split("would slow it ")[1].split("×")[0])
    assert promised > AUTO_RETIME
    result = edit_trajectory(arm, traj, edit, retime=True)
    assert result.retime_factor == pytest.approx(promised, abs=0.005)  # the factor the message named
    assert result.trajectory.duration == pytest.approx(traj.duration * result.retime_factor)
    assert "slower" in result.retime_summary and " at " in result.retime_summary  # where it was slowed
    check_limits(arm, result.trajectory)  # within the speed and acceleration limits
    assert retime_factor(arm, result.trajectory) <= 1.0
    gate_dry_run(arm, result.trajectory, dt=0.01)  # and the gate passes it unchanged at the replay rate
    assert np.abs(result.achieved_poses[:, :3, 3] - result.target_poses[:, :3, 3]).max() < 1e-6


def test_a_small_warp_is_re_timed_locally_without_being_asked() -> None:
    arm, traj = plan("wx250s", speed=1.0)
    uniform = edit_trajectory(arm, traj, warp_edit(len(traj) // 2, [0.0, 0.0, 0.01], 8, 0.0), retime=True)
    assert 1.0 < uniform.retime_factor <= AUTO_RETIME
    result = edit_trajectory(arm, traj, warp_edit(len(traj) // 2, [0.0, 0.0, 0.01], 8, 0.0))
    assert result.retime_factor == pytest.approx(uniform.retime_factor)
    # only around the warped sample: the stretches slowed lie within the warp's reach of it
    assert result.retime_summary and "×" in result.retime_summary
    gate_dry_run(arm, result.trajectory, dt=0.01)


def test_the_gate_dry_run_catches_a_step_that_check_limits_lets_through() -> None:
    arm = load("wx250s")
    t = np.arange(60) * 0.01
    q = np.tile(np.radians(START["wx250s"]), (60, 1))
    q[30:, 1] += 0.025  # one 1.4 deg step: within the speed limit and the windowed acceleration limit
    bad = Trajectory(t, q)
    check_limits(arm, bad)  # the replay check alone would let it through
    with pytest.raises(PlanningError, match="safety gate") as caught:
        gate_dry_run(arm, bad)
    assert "shoulder" in str(caught.value) and "t = 0.300 s" in str(caught.value)


def kinked(arm: armctl.Arm) -> Trajectory:
    """A recording a host stall left a kink in: a 1.4 deg step of the shoulder, within the speed limit and the
    windowed acceleration limit (the reader and replay's conditioning leave it as it is) but limited by the gate."""
    t = np.arange(60) * 0.01
    q = np.tile(np.radians(START["wx250s"]), (60, 1))
    q[30:, 1] += 0.025
    return Trajectory(t, q)


def test_an_edit_that_makes_a_recording_no_faster_keeps_its_timing() -> None:
    """One rule, replay's: the identity edit and a 0.1 mm warp of a kinked recording keep its timing (replay
    plays them exactly as it plays the recording: conditioning leaves all three as they are)."""
    arm = load("wx250s")
    bad = kinked(arm)
    with pytest.raises(PlanningError, match="safety gate"):
        gate_dry_run(arm, bad)  # the stricter rule, which re-timed such edits, would not pass it
    assert not condition(arm, bad).changed  # replay plays the recording as it is
    for edit in (lambda poses, times, orientation: poses, warp_edit(30, [0.0, 0.0, 1e-4], 10, 0.0)):
        result = edit_trajectory(arm, bad, edit)
        assert result.retime_factor == 1.0 and not result.retime_summary
        np.testing.assert_array_equal(result.trajectory.t, bad.t)
        assert not condition(arm, result.trajectory).changed


def test_an_edit_that_makes_a_recording_faster_is_re_timed() -> None:
    """A warp of the kinked recording that makes it faster than replay would play it (here 2 cm across 5
    samples) is re-timed, so that the gate passes it unchanged."""
    arm = load("wx250s")
    bad = kinked(arm)
    edit = warp_edit(15, [0.0, 0.0, 0.02], 3, 0.0)
    result = edit_trajectory(arm, bad, edit, retime=True)
    assert result.retime_factor > 1.0 and result.retime_summary
    gate_dry_run(arm, result.trajectory, dt=0.01)
    check_limits(arm, result.trajectory)


def test_an_edit_of_a_recording_is_refused_only_for_the_re_timing_it_adds() -> None:
    """A file 1.25× too fast for the limits (replay re-times it to the plan's 0.70 s): a 2 cm warp needs 1.70×
    the file's time but only 1.36× what replay needs for the file itself, and is re-timed unasked; a 4 cm one
    adds 1.59× (more than AUTO_RETIME) and is refused, naming the factor retime=True applies."""
    arm, traj = plan("wx250s", speed=1.0)
    fast = traj.scaled(1 / 1.25)
    replayed = condition(arm, fast).trajectory.duration
    assert replayed == pytest.approx(traj.duration, abs=0.011)
    result = edit_trajectory(arm, fast, warp_edit(len(fast) // 2, [0.0, 0.0, 0.02], 8, 0.0))
    assert result.retime_factor > AUTO_RETIME and result.trajectory.duration / replayed <= AUTO_RETIME
    gate_dry_run(arm, result.trajectory, dt=control_period(fast))  # the period it is edited for: 8 ms
    edit = warp_edit(len(fast) // 2, [0.0, 0.0, 0.04], 8, 0.0)
    with pytest.raises(PlanningError, match="re-timing would slow it") as caught:
        edit_trajectory(arm, fast, edit)
    promised = float(str(caught.value).split("would slow it ")[1].split("×")[0])
    assert edit_trajectory(arm, fast, edit, retime=True).retime_factor == pytest.approx(promised, abs=0.005)


def test_the_gate_dry_run_names_a_prismatic_joint_in_mm() -> None:
    """A 0.3 mm step of the rail's carriage from rest: within its 40 mm/s, but the gate's first tick from rest
    may move it only a·dt² = 200 mm/s² × (10 ms)² = 0.02 mm; the refusal says so in mm, as the file does."""
    arm = load("linear_rail")
    t = np.arange(60) * 0.01
    q = np.full((60, 1), 0.5)
    q[30:, 0] += 0.0003
    bad = Trajectory(t, q)
    check_limits(arm, bad)
    with pytest.raises(PlanningError, match="safety gate") as caught:
        gate_dry_run(arm, bad)
    assert "carriage at t = 0.300 s (near sample 30): commanded 500.300 mm, sent 500.020 mm (" in str(caught.value)
