"""armctl.motion.joint_path: the samples a path is made of are checked in each joint's own unit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armctl.errors import PlanningError
from armctl.motion.joint_path import MAX_STEP, check_samples


def test_a_prismatic_joints_jump_is_20_mm_and_said_in_mm() -> None:
    """MAX_STEP is 20 deg, 20 mm on a prismatic joint (unscaled it let a slide jump 349 mm): a 25 mm step of the
    rail's carriage is a jump, named in mm; a 15 mm step is not."""
    assert check_samples([[0.5], [0.515]], prismatic=[True]).shape == (2, 1)
    with pytest.raises(PlanningError) as caught:
        check_samples([[0.5], [0.5], [0.525]], "rec.csv", joint_names=["carriage"], prismatic=[True])
    assert str(caught.value) == (
        "rec.csv: sample 2: carriage jumps 25.0 mm from the previous sample (more than 20 mm): the path is not "
        "continuous, it cannot be timed"
    )


def test_a_revolute_joints_jump_is_20_deg() -> None:
    assert math.degrees(MAX_STEP) == pytest.approx(20.0)
    check_samples(np.radians([[0.0, 0.0], [0.0, 19.9]]), prismatic=[True, False])
    with pytest.raises(PlanningError) as caught:
        check_samples(np.radians([[0.0, 0.0], [0.0, 25.0]]), "rec.csv")
    assert str(caught.value) == (
        "rec.csv: sample 1: joint 2 jumps 25.0 deg from the previous sample (more than 20 deg): the path is not "
        "continuous, it cannot be timed"
    )
