"""Conditioning a file before replay: a recording that comes to rest against the workspace is cut at its first
touch, checked against the workspace screen (:func:`armctl.motion.collision.outside`) sample by sample; a file
that passes through the keep-out and ends clear is left for replay to refuse."""

from __future__ import annotations

import math

import numpy as np

from armctl.motion.collision import first_violation, outside
from armctl.motion.conditioning import CONTACT_END, condition, cut_at_rest_contact
from armctl.motion.trajectory import Trajectory
from tests.helpers import CONTROL_DT, assert_feasible, load

OMX = load("open_manipulator_x")


def elbow_sweep(degrees: np.ndarray) -> Trajectory:
    """The OM-X from home with its elbow at ``degrees`` (N,) above home, one sample per control tick: from
    about 60 deg on, the tool is inside the table."""
    q = np.tile(OMX.home, (len(degrees), 1))
    q[:, 2] += np.radians(degrees)
    return Trajectory(np.arange(len(degrees)) * CONTROL_DT, q)


def test_a_recording_that_ends_on_the_table_is_cut_before_its_first_touch() -> None:
    falling = elbow_sweep(np.concatenate([np.linspace(0.0, 70.0, 150), np.full(30, 70.0)]))  # falls, lies there
    inside = outside(OMX, falling.q)
    first = int(np.flatnonzero(inside)[0])
    assert 10 < first < 150 and inside[-1]  # the reference: clear at first, in the table at the end
    cut, why = cut_at_rest_contact(OMX, falling)
    assert why is not None and "table" in why[1]
    assert len(cut) == first and math.isclose(why[0], falling.t[first])
    assert not np.any(outside(OMX, cut.q))
    conditioned = condition(OMX, falling)
    assert conditioned.cut is not None and "cut at" in conditioned.summary()
    # brought to rest within the limits, clear of the table all the way
    assert first_violation(OMX, conditioned.trajectory) is None
    assert_feasible(OMX, conditioned.trajectory)


def test_a_recording_that_bounces_clear_at_the_end_is_cut_too() -> None:
    degrees = np.concatenate([np.linspace(0.0, 70.0, 150), np.full(10, 70.0), [64.0, 57.0, 50.0]])
    bounced = elbow_sweep(degrees)
    assert not outside(OMX, bounced.q[-1:])[0]  # clear at the very end, inside 0.03 s before it
    cut, why = cut_at_rest_contact(OMX, bounced)
    assert why is not None and not np.any(outside(OMX, cut.q))


def test_a_file_that_passes_through_the_table_and_ends_clear_is_not_cut() -> None:
    ticks = int(CONTACT_END / CONTROL_DT) + 20
    through = elbow_sweep(np.concatenate([np.linspace(0.0, 70.0, 150), np.linspace(70.0, 0.0, 150), np.zeros(ticks)]))
    assert np.any(outside(OMX, through.q)) and not outside(OMX, through.q[-1:])[0]
    cut, why = cut_at_rest_contact(OMX, through)
    assert why is None and cut is through
    assert first_violation(OMX, condition(OMX, through).trajectory) is not None  # replay refuses it


def test_a_file_clear_of_the_workspace_is_left_as_it_is() -> None:
    clear = elbow_sweep(np.linspace(0.0, 20.0, 40))
    assert not np.any(outside(OMX, clear.q))
    assert cut_at_rest_contact(OMX, clear) == (clear, None)


def test_clamps_and_jumps_of_a_prismatic_joint_are_said_in_mm() -> None:
    """The rail's carriage read 0.5 mm and 1.5 mm past its 1000 mm limit is clamped, said in mm; an arm of both
    kinds says both; a 25 mm step is a jump (20 mm on a prismatic joint, as 20 deg on a revolute one)."""
    import pytest

    import armctl
    from armctl.errors import TrajectoryError
    from armctl.motion.conditioning import clamp_into_limits
    from tests.helpers import ROOT

    rail = load("linear_rail")
    t = np.arange(5) * 0.01
    clamped = clamp_into_limits(rail, Trajectory(t, np.array([[0.999], [0.9995], [1.0005], [1.0015], [1.0]])))
    assert clamped.trajectory.q[:, 0].max() == 1.0
    assert clamped.summary() == "2 samples clamped ≤ 1.50 mm into the limits"
    planar = armctl.load_arm(ROOT / "tests" / "data" / "planar_xy_theta.toml")
    q = np.array([[0.495, 0.0, math.radians(179.0)]] * 3 + [[0.5015, 0.0, math.radians(180.5)]] * 2)
    assert clamp_into_limits(planar, Trajectory(t, q)).summary() == (
        "2 samples clamped ≤ 0.50 deg and ≤ 1.50 mm into the limits"
    )
    q = np.zeros((5, 4))
    q[:, 3] = OMX.upper[3] - math.radians(1.0)
    q[-1, 3] = OMX.upper[3] + math.radians(0.5)
    assert clamp_into_limits(OMX, Trajectory(t, q)).summary() == "1 sample clamped ≤ 0.50 deg into the limits"
    with pytest.raises(TrajectoryError) as caught:
        clamp_into_limits(rail, Trajectory(t, np.array([[0.5], [0.5], [0.525], [0.525], [0.525]])))
    assert str(caught.value) == (
        "trajectory: sample 2: carriage jumps 25.0 mm from the previous sample (more than 20 mm): not a continuous path"
    )
