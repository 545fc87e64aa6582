"""armctl.model.arm: the arm as immutable data, whose kinematic constants are computed when first needed."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from armctl.kinematics.chain import chain_constants
from tests.helpers import ROOT, load


def test_the_arm_as_data_does_not_import_the_kinematics_until_asked() -> None:
    code = (
        "import sys, armctl\n"
        "arm = armctl.load_arm('hardware_configs/wx250s.toml')\n"
        "print('armctl.kinematics.chain' in sys.modules)\n"
        "arm.fk(arm.home)\n"
        "print('armctl.kinematics.chain' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "True"]


def test_chain_constants_are_computed_once_read_only_and_follow_a_replaced_arm() -> None:
    arm = load("wx250s")
    assert "chain_constants" not in vars(arm)  # not computed yet
    M = arm.chain_constants
    assert M is arm.chain_constants and M.shape == (arm.n + 1, 4, 4)
    assert np.array_equal(M, chain_constants(arm))
    with pytest.raises(ValueError, match="read-only"):
        M[0, 0, 0] = 2.0
    base = arm.base.copy()
    base[0, 3] += 0.5  # the whole arm 0.5 m along the world x axis
    moved = dataclasses.replace(arm, base=base)
    assert np.allclose(moved.chain_constants[0][:3, 3], M[0][:3, 3] + [0.5, 0.0, 0.0])
    assert np.allclose(moved.fk(arm.home)[:3, 3], arm.fk(arm.home)[:3, 3] + [0.5, 0.0, 0.0])


def test_the_arm_is_frozen() -> None:
    arm = load("open_manipulator_x")
    with pytest.raises(dataclasses.FrozenInstanceError):
        arm.name = "other"  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        arm.lower[0] = 0.0
