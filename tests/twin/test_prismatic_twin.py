"""A prismatic joint in the twin is a slide joint on the DH frame's z axis: the twin's frames equal the DH FK
(standard and modified convention, mixed with revolute joints), and the rail's carriage moves on its servo."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import armctl  # noqa: E402
from armctl.model.arm_file import parse_arm  # noqa: E402
from armctl.transforms import rotation_angle  # noqa: E402
from armctl.twin.mjcf import FF, POS, VEL, load_model  # noqa: E402
from tests.helpers import DATA, load  # noqa: E402


def modified_gantry() -> armctl.Arm:
    """Modified DH: a revolute column, a slide along its twisted axis, a revolute wrist (a, α on every row)."""
    rows = [
        {"name": "column", "a": 0.0, "alpha": 0.0, "d": 0.1, "lower": -170.0, "upper": 170.0},
        {
            "name": "reach",
            "type": "prismatic",
            "a": 0.05,
            "alpha": -90.0,
            "d": 0.1,
            "theta_offset": 20.0,
            "lower": 0.0,
            "upper": 300.0,
        },
        {"name": "wrist", "a": 0.02, "alpha": 90.0, "d": 0.03, "lower": -170.0, "upper": 170.0},
    ]
    for row in rows:
        row["max_velocity"] = 100.0
    return parse_arm({"name": "modified_gantry", "dh": "modified", "joints": rows, "tool": {"xyz": [0.0, 0.0, 0.05]}})


@pytest.mark.parametrize(
    "make", [lambda: armctl.load_arm(DATA / "planar_xy_theta.toml"), lambda: load("linear_rail"), modified_gantry]
)
def test_slide_joints_and_frame_sites_equal_the_dh_fk(make) -> None:
    arm = make()
    model = load_model(arm, scene=False)
    data = mujoco.MjData(model)
    ids = [model.joint(j.name).id for j in arm.joints]
    kinds = [mujoco.mjtJoint.mjJNT_SLIDE if j.prismatic else mujoco.mjtJoint.mjJNT_HINGE for j in arm.joints]
    assert [model.jnt_type[i] for i in ids] == kinds
    np.testing.assert_allclose(model.jnt_range[ids], np.c_[arm.lower, arm.upper], atol=1e-12)  # m for a slide
    qadr = [model.jnt_qposadr[i] for i in ids]
    sites = [model.site("base_frame").id] + [model.site(f"{j.name}_frame").id for j in arm.joints]
    sites.append(model.site("tool").id)
    for q in arm.random_q(np.random.default_rng(0), 200):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        frames = arm.fk_all(q)
        for k, site in enumerate(sites):
            np.testing.assert_allclose(data.site_xpos[site], frames[k][:3, 3], atol=1e-9)
            assert rotation_angle(data.site_xmat[site].reshape(3, 3).T @ frames[k][:3, :3]) < 1e-9


def test_the_rails_carriage_follows_a_position_command_on_the_twin() -> None:
    rail = load("linear_rail")
    model = load_model(rail)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    cadr = int(model.actuator_ctrladr[model.actuator("carriage").id])
    data.ctrl[cadr + POS], data.ctrl[cadr + VEL], data.ctrl[cadr + FF] = 0.52, 0.0, 0.0  # 20 mm from home
    mujoco.mj_step(model, data, int(round(2.0 / model.opt.timestep)))
    assert data.qpos[model.joint("carriage").qposadr[0]] == pytest.approx(0.52, abs=5e-4)
    tool = data.site_xpos[model.site("tool").id]
    np.testing.assert_allclose(tool, rail.fk([data.qpos[0]])[:3, 3], atol=1e-9)
