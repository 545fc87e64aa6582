"""armctl.motion.tracking: following tool poses by IK sample by sample, refusing branch jumps, reporting every failure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armctl.motion.tracking import BRANCH_JUMP, track_poses
from armctl.transforms import matrix_from_rotvec, pose
from tests.helpers import load

ARM = load("wx250s")
START = np.radians([20, -10, 15, 10, 20, 5])  # away from the wrist singularity of the home pose


def _path(samples: int = 10) -> np.ndarray:
    """Joints (samples, n) rad: a short, smooth joint-space path from START."""
    return START + np.linspace(0.0, 0.1, samples)[:, None]


def test_tracking_the_fk_of_a_path_gives_the_path_back() -> None:
    q = _path()
    solved, failures = track_poses(ARM, ARM.fk(q), q[0])
    assert failures == [] and np.abs(solved - q).max() < 1e-6


def test_a_branch_jump_is_refused_and_every_one_is_reported() -> None:
    q = _path()
    targets = ARM.fk(q)
    targets[5, :3, :3] = targets[5, :3, :3] @ matrix_from_rotvec([0.0, 0.0, math.radians(45.0)])  # a sudden twist
    solved, failures = track_poses(ARM, targets, q[0], retries=4)
    assert [(f.index, f.kind) for f in failures] == [(5, "branch_jump"), (6, "branch_jump")]  # in, and back out
    assert all(f.jump > BRANCH_JUMP and "would jump" in f.reason(ARM) for f in failures)
    assert np.abs(ARM.fk(solved[7:])[:, :3, 3] - targets[7:, :3, 3]).max() < 1e-6  # tracking went on


def test_an_unreachable_sample_is_reported_with_its_distance_and_tracking_goes_on() -> None:
    q = _path()
    targets = ARM.fk(q)
    targets[4] = targets[4] @ pose([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])  # 2 m along the tool axis: out of reach
    solved, failures = track_poses(ARM, targets, q[0])
    assert [(f.index, f.kind) for f in failures] == [(4, "unreachable")]  # the sample after it is not judged a jump
    failure = failures[0]
    assert failure.status is not None and failure.pos_err > 1.0 and "not reachable" in failure.reason(ARM)
    assert np.array_equal(failure.target, targets[4])
    assert np.abs(ARM.fk(solved[5:])[:, :3, 3] - targets[5:, :3, 3]).max() < 1e-6


def test_stop_at_first_stops_at_the_first_failure() -> None:
    q = _path()
    targets = ARM.fk(q)
    targets[3] = targets[3] @ pose([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
    targets[6] = targets[6] @ pose([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
    _, every = track_poses(ARM, targets, q[0])
    _, first = track_poses(ARM, targets, q[0], stop_at_first=True)
    assert [f.index for f in every] == [3, 6] and [f.index for f in first] == [3]


def test_check_first_judges_the_first_sample_against_the_start() -> None:
    q = _path()
    far = START.copy()
    far[0] += math.radians(40.0)  # the first target is 40 deg of waist away from q_start
    targets = ARM.fk(q)
    _, checked = track_poses(ARM, targets, far)
    _, seeded = track_poses(ARM, targets, far, check_first=False)
    assert [(f.index, f.kind) for f in checked] == [(0, "branch_jump")] and seeded == []


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="targets"):
        track_poses(ARM, np.eye(4), START)
    with pytest.raises(ValueError, match="q_start"):
        track_poses(ARM, ARM.fk(_path()), START[:3])
    with pytest.raises(ValueError, match="reference"):
        track_poses(ARM, ARM.fk(_path()), START, reference=_path(4))


def test_a_redundant_task_drifts_away_from_a_limit_in_its_null_space_not_onto_it() -> None:
    arm = load("open_manipulator_x")
    start = np.radians([0.0, -30.0, 20.0, 105.0])  # joint4 8 deg from its upper limit (112.9 deg)
    p0 = arm.fk(start)[:3, 3]
    targets = np.broadcast_to(np.eye(4), (200, 4, 4)).copy()
    targets[:, :3, 3] = p0 + np.linspace(0.0, 1.0, 200)[:, None] * np.array([0.0, 0.0, 0.04])  # straight up
    mask = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    plain, failures = track_poses(arm, targets, start, mask)
    assert failures == []
    avoiding, failures = track_poses(arm, targets, start, mask, avoid_limits=1.0)
    assert failures == []
    # the tool follows the targets either way (the secondary task does not disturb the primary one)
    np.testing.assert_allclose(arm.fk(avoiding)[:, :3, 3], targets[:, :3, 3], atol=1e-6)
    room_plain, room_avoiding = arm.upper[3] - plain[:, 3], arm.upper[3] - avoiding[:, 3]
    assert room_plain[-1] < np.radians(4.0)  # the nearest solution drifts onto the limit (measured 3.1 deg)
    assert room_avoiding[-1] > np.radians(15.0)  # the secondary task keeps it away (measured 21.8 deg)
    assert room_avoiding.min() >= room_avoiding[0] - 1e-9  # and never closer than it started


def test_a_prismatic_joints_branch_jump_is_20_mm_and_said_in_mm() -> None:
    """BRANCH_JUMP is 20 deg, 20 mm on a prismatic joint: the rail's carriage asked to move 25 mm between two
    samples has jumped (unscaled, a slide could jump 349 mm unnoticed); 15 mm has not."""
    rail = load("linear_rail")
    _, failures = track_poses(rail, np.array([rail.fk([0.5]), rail.fk([0.515])]), [0.5])
    assert failures == []
    _, failures = track_poses(rail, np.array([rail.fk([0.5]), rail.fk([0.525])]), [0.5])
    assert len(failures) == 1 and failures[0].index == 1 and failures[0].jump == pytest.approx(0.025)
    assert failures[0].reason(rail) == "carriage would jump 25 mm (a branch change or a singularity)"
