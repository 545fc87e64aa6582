"""A WidowX 250 on a linear rail (hardware_configs/rigs/wx250s_on_rail.toml): the tool is the rail's offset
times the arm's FK, by hand; the rig Jacobian's rail column is the rail axis (central differences); IK
round trips use the rail to reach goals the arm alone cannot."""

from __future__ import annotations

import math

import numpy as np

from armctl.rig.ik import solve_rig
from armctl.rig.kinematics import fk_end_effectors, jacobians
from armctl.rig.rig_file import load_rig
from armctl.transforms import rotvec_from_matrix
from tests.helpers import load
from tests.rig.sample_rigs import CONFIGS

RIG = CONFIGS / "rigs" / "wx250s_on_rail.toml"


def yaw(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def test_the_tool_is_the_rail_offset_times_the_arms_fk() -> None:
    rig, wx = load_rig(RIG), load("wx250s")
    assert rig.joint_names[0] == "rail/carriage" and rig.n == 7
    rng = np.random.default_rng(0)
    for q in rng.uniform(rig.lower, rig.upper, (100, rig.n)):
        carriage = np.eye(4)
        carriage[:3, 3] = [q[0], 0.0, 0.09]  # the carriage plate: x = q, 50 mm base + 40 mm plate
        expected = carriage @ yaw(90.0) @ wx.fk(q[1:])
        np.testing.assert_allclose(fk_end_effectors(rig, q)["arm"], expected, atol=1e-14)


def test_the_rig_jacobian_equals_central_differences_with_the_rail_column_its_axis() -> None:
    rig = load_rig(RIG)
    rng = np.random.default_rng(1)
    h = 1e-6
    for q in rng.uniform(rig.lower + 1e-3, rig.upper - 1e-3, (20, rig.n)):
        J = jacobians(rig, q)["arm"]
        for j in range(rig.n):
            dq = np.zeros(rig.n)
            dq[j] = h
            Tp, Tm = fk_end_effectors(rig, q + dq)["arm"], fk_end_effectors(rig, q - dq)["arm"]
            np.testing.assert_allclose(J[:3, j], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-8)
            np.testing.assert_allclose(J[3:, j], rotvec_from_matrix(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(J[:, 0], [1.0, 0, 0, 0, 0, 0], atol=1e-15)


def test_ik_reaches_along_the_rail_where_the_arm_alone_cannot() -> None:
    rig = load_rig(RIG)
    rng = np.random.default_rng(2)
    for seed in range(5):
        truth = rng.uniform(rig.lower, rig.upper)
        truth[0] = rng.uniform(0.8, 1.0)  # far along the rail from where IK starts (mid-rail)
        goal = fk_end_effectors(rig, truth)["arm"]
        result = solve_rig(rig, {"arm": goal}, q0=rig.home, seed=seed)
        assert result.success, (result.pos_err, result.rot_err)
        assert rig.within_limits(result.q)
        np.testing.assert_allclose(fk_end_effectors(rig, result.q)["arm"], goal, atol=1e-5)
