"""The twin is the DH description: same FK, same limits, servo-like actuators, committed files up to date.

Every shipped arm description in ``hardware_configs/`` has a generated model in ``sim/<arm>/``; the tests read the
committed files (what a user opens in MuJoCo), and check that regenerating them changes nothing.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import armctl  # noqa: E402
from armctl.dynamics.bodies import load_bounds  # noqa: E402
from armctl.dynamics.drives import drives  # noqa: E402
from armctl.transforms import rotation_angle  # noqa: E402
from armctl.twin import mjcf as twin  # noqa: E402
from armctl.twin.geometry import FINGER_CLOSED, FINGER_OPEN, finger_opening  # noqa: E402
from tests.helpers import CONFIGS, ROOT, hand_moved, load  # noqa: E402

SIM = ROOT / "sim"
TOL = 1e-9
N_RANDOM = 200


def scene_model(arm: armctl.Arm) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SIM / arm.name / "scene.xml"))


def joint_qadr(model: mujoco.MjModel, arm: armctl.Arm) -> np.ndarray:
    return np.array([model.joint(j.name).qposadr[0] for j in arm.joints])


def actuator_cadr(model: mujoco.MjModel, name: str) -> int:
    return int(model.actuator_ctrladr[model.actuator(name).id])


def warnings(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}


# --------------------------------------------------------------------------------------------- kinematics


def test_tool_and_frame_sites_equal_dh_fk(arm: armctl.Arm) -> None:
    model = scene_model(arm)
    data = mujoco.MjData(model)
    qadr = joint_qadr(model, arm)
    sites = [model.site("base_frame").id] + [model.site(f"{j.name}_frame").id for j in arm.joints]
    sites.append(model.site("tool").id)
    rng = np.random.default_rng(3)
    worst_pos = worst_rot = 0.0
    for q in arm.random_q(rng, N_RANDOM):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        frames = arm.fk_all(q)
        np.testing.assert_allclose(frames[-1], arm.fk(q), atol=1e-12)
        for k, site in enumerate(sites):
            worst_pos = max(worst_pos, float(np.abs(data.site_xpos[site] - frames[k][:3, 3]).max()))
            R = data.site_xmat[site].reshape(3, 3)
            worst_rot = max(worst_rot, float(rotation_angle(R.T @ frames[k][:3, :3])))
    assert worst_pos < TOL, f"position error {worst_pos} m"
    assert worst_rot < TOL, f"rotation error {worst_rot} rad"


def test_joints_are_hinges_named_ordered_and_ranged_in_radians(arm: armctl.Arm) -> None:
    root = ET.parse(SIM / arm.name / f"{arm.name}.xml").getroot()
    assert root.find("compiler").get("angle") == "radian"  # MuJoCo's default is degrees
    model = scene_model(arm)
    ids = [model.joint(j.name).id for j in arm.joints]
    kinds = [mujoco.mjtJoint.mjJNT_SLIDE if j.prismatic else mujoco.mjtJoint.mjJNT_HINGE for j in arm.joints]
    assert [model.jnt_type[i] for i in ids] == kinds  # a prismatic joint slides (range in m)
    assert list(joint_qadr(model, arm)) == sorted(joint_qadr(model, arm)), "qpos order = config order"
    np.testing.assert_allclose(model.jnt_range[ids], np.c_[arm.lower, arm.upper], rtol=0, atol=1e-12)
    assert all(model.jnt_limited[ids])
    ctrl = np.array([model.actuator(j.name).ctrlrange[0] for j in arm.joints])  # the position input's range
    np.testing.assert_allclose(ctrl, np.c_[arm.lower, arm.upper], rtol=0, atol=1e-12)
    if arm.gripper is not None:
        g = model.joint(arm.gripper.name)
        np.testing.assert_allclose(g.range, [arm.gripper.lower, arm.gripper.upper], atol=1e-12)


def test_gripper_leaves_tool_fk_alone_and_fingers_follow_the_servo() -> None:
    arm = load("open_manipulator_x")
    model = scene_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    tool = model.site("tool").id
    poses = []
    for angle in (arm.gripper.open, arm.gripper.closed):
        data.qpos[model.joint(arm.gripper.name).qposadr] = angle
        mujoco.mj_kinematics(model, data)
        poses.append((data.site_xpos[tool].copy(), data.site_xmat[tool].copy()))
    np.testing.assert_array_equal(poses[0][0], poses[1][0])
    np.testing.assert_array_equal(poses[0][1], poses[1][1])
    assert finger_opening(arm, arm.gripper.open) == pytest.approx(FINGER_OPEN)
    assert finger_opening(arm, arm.gripper.closed) == pytest.approx(FINGER_CLOSED)
    data.ctrl[actuator_cadr(model, arm.gripper.name)] = arm.gripper.closed
    mujoco.mj_step(model, data, 500)
    for side in ("left", "right"):
        assert data.qpos[model.joint(f"gripper_finger_{side}").qposadr[0]] == pytest.approx(FINGER_CLOSED, abs=5e-4)


# ------------------------------------------------------------------------------------------------- physics


def test_gravity_on_and_no_self_collision(arm: armctl.Arm) -> None:
    model = scene_model(arm)
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -9.81])
    moving = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    floor = model.geom("floor").id

    def collide(a: int, b: int) -> bool:
        contype, conaffinity = model.geom_contype, model.geom_conaffinity
        return bool(contype[a] & conaffinity[b] or contype[b] & conaffinity[a])

    assert not any(collide(a, b) for a in moving for b in moving if a < b)
    # an arm standing on a table: its first body (the column on the base) rests in it and does not touch it
    column = model.body(f"{arm.joints[0].name}_link").id if arm.workspace.table_z is not None else -1
    assert all(collide(floor, g) for g in moving if model.geom_bodyid[g] != column)
    assert not any(collide(floor, g) for g in moving if model.geom_bodyid[g] == column)
    if arm.workspace.table_z is not None:
        assert model.geom("floor").pos[2] == arm.workspace.table_z  # the twin's table is the description's


def test_masses_and_inertias_are_plausible(arm: armctl.Arm) -> None:
    model = scene_model(arm)
    masses = model.body_mass[1:]
    assert np.all(masses > 0.005) and masses.sum() < 5.0
    assert np.all(model.body_inertia[1:] > 0)


def test_servos_can_hold_the_arm_against_gravity(arm: armctl.Arm) -> None:
    """At random poses the gravity torque stays within the bound the drives were sized by, and within half the
    actuator's force range; a real servo's force range is its stall torque (twice with a shadow servo)."""
    if why := hand_moved(arm):
        pytest.skip(why)
    model = scene_model(arm)
    data = mujoco.MjData(model)
    qadr = joint_qadr(model, arm)
    dofs = np.array([model.joint(j.name).dofadr[0] for j in arm.joints])
    force = np.array([model.actuator(j.name).forcerange[1] for j in arm.joints])
    bound, _ = load_bounds(arm)
    for q in arm.random_q(np.random.default_rng(5), 100):
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        gravity = np.abs(data.qfrc_bias[dofs])
        assert np.all(gravity <= bound + 1e-9) and np.all(gravity <= 0.5 * force)
    for joint, drive in zip(arm.joints, drives(arm)):
        if joint.servo is not None:  # a prismatic joint's servo: through its lead, r = 2π / lead rad per m
            ratio = 1.0 if joint.servo.lead is None else 2 * math.pi / joint.servo.lead
            assert drive.force == pytest.approx(ratio * len(joint.servo.ids) * joint.servo.model.stall_torque)
            assert drive.gear == pytest.approx(ratio)


def test_scene_simulates_random_commands_for_2s_without_warnings(arm: armctl.Arm) -> None:
    model = scene_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(11)
    cadr = [actuator_cadr(model, j.name) for j in arm.joints]
    steps = int(round(0.2 / model.opt.timestep))
    while data.time < 2.0 - 1e-9:
        data.ctrl[cadr] = arm.random_q(rng)
        if arm.gripper is not None:
            data.ctrl[actuator_cadr(model, arm.gripper.name)] = rng.uniform(arm.gripper.lower, arm.gripper.upper)
        mujoco.mj_step(model, data, steps)
        assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert data.time == pytest.approx(2.0)
    assert warnings(data) == {}


def test_30_degree_steps_settle_like_a_servo(arm: armctl.Arm) -> None:
    """From home with gravity on, a 30° step on each joint settles to within 0.5° in under 1.5 s of simulated
    time, is not instantaneous, and no joint leaves its range on the way (a prismatic joint: 30 mm, within 0.5 mm)."""
    if why := hand_moved(arm):
        pytest.skip(why)
    model = scene_model(arm)
    data = mujoco.MjData(model)
    qadr = joint_qadr(model, arm)
    cadr = [actuator_cadr(model, j.name) for j in arm.joints]
    for i in range(arm.n):
        step, tol = math.radians(30.0) * arm.per_radian[i], math.radians(0.5) * arm.per_radian[i]
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        target = arm.home.copy()
        target[i] += step if arm.home[i] + step <= arm.upper[i] - math.radians(5) * arm.per_radian[i] else -step
        data.ctrl[cadr] = target
        settled_at, lo, hi = 0.0, arm.home.copy(), arm.home.copy()
        progress_50ms = None
        while data.time < 2.0:
            mujoco.mj_step(model, data)
            q = data.qpos[qadr]
            lo, hi = np.minimum(lo, q), np.maximum(hi, q)
            if abs(q[i] - target[i]) > tol:
                settled_at = data.time
            if progress_50ms is None and data.time >= 0.05 - 1e-9:
                progress_50ms = abs(q[i] - arm.home[i])
        name = arm.joints[i].name
        assert settled_at < 1.5, f"{name}: still > 0.5° off at t = {settled_at:.3f} s"
        assert progress_50ms < 0.5 * step, f"{name}: moved {math.degrees(progress_50ms):.1f}° in 50 ms"
        assert np.all(lo >= arm.lower - 1e-9) and np.all(hi <= arm.upper + 1e-9), f"{name}: left the range"
        assert warnings(data) == {}


# ----------------------------------------------------------------------------------------- files, render


def _same_xml(a: ET.Element, b: ET.Element, where: str) -> None:
    """Same elements and attributes; numbers equal to 1e-12 relative (the last bit of a cosine may differ
    between libm builds), everything else exactly."""
    assert (a.tag, sorted(a.attrib), len(a)) == (b.tag, sorted(b.attrib), len(b)), where
    for key, value in a.attrib.items():
        try:
            x, y = np.array(value.split(), dtype=float), np.array(b.attrib[key].split(), dtype=float)
        except ValueError:
            assert value == b.attrib[key], f"{where}/{a.tag}@{key}"
            continue
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15, err_msg=f"{where}/{a.tag}@{key}")
    for i, (ca, cb) in enumerate(zip(a, b)):
        _same_xml(ca, cb, f"{where}/{a.tag}[{i}]")


def test_committed_files_are_fresh(arm: armctl.Arm, tmp_path: Path) -> None:
    for path in twin.export(arm, tmp_path):
        committed = SIM / arm.name / path.name
        hint = f"{committed} is stale: run `armctl twin export {arm.path}`"
        assert committed.exists(), hint
        _same_xml(ET.parse(path).getroot(), ET.parse(committed).getroot(), hint)


def test_every_config_has_a_twin_and_nothing_else_is_in_sim() -> None:
    names = {armctl.load_arm(p).name for p in CONFIGS}
    folders = {p.name for p in SIM.iterdir() if p.is_dir()}
    assert folders == names
    for name in names:
        assert {p.name for p in (SIM / name).iterdir()} == {f"{name}.xml", "scene.xml"}
    assert (SIM / "README.md").exists()


def test_export_twin_writes_a_loadable_scene(tmp_path: Path) -> None:
    config = ROOT / "hardware_configs" / "planar_2link.toml"
    paths = twin.export_twin(config, sim_root=tmp_path)
    assert paths == [tmp_path / "planar_2link" / "planar_2link.xml", tmp_path / "planar_2link" / "scene.xml"]
    model = mujoco.MjModel.from_xml_path(str(paths[1]))
    assert model.njnt == 2


def test_export_is_named_after_the_config_file_not_the_arm_name(tmp_path: Path) -> None:
    config = tmp_path / "my_arm.toml"
    text = (ROOT / "hardware_configs" / "planar_2link.toml").read_text()
    config.write_text(text)
    paths = twin.export_twin(config, sim_root=tmp_path / "sim")
    assert paths == [tmp_path / "sim" / "my_arm" / "my_arm.xml", tmp_path / "sim" / "my_arm" / "scene.xml"]
    assert 'include file="my_arm.xml"' in paths[1].read_text()
    assert mujoco.MjModel.from_xml_path(str(paths[1])).njnt == 2


@pytest.mark.parametrize("evil", ["/tmp/armctl_pwned/evil", "../../pwned2", "a/b"])
def test_a_path_as_the_arm_name_is_refused_and_nothing_is_written(tmp_path: Path, evil: str) -> None:
    text = (ROOT / "hardware_configs" / "planar_2link.toml").read_text()
    config = tmp_path / "cfg" / "planar.toml"
    config.parent.mkdir()
    config.write_text(text.replace('name = "planar_2link"', f'name = "{evil}"', 1))
    with pytest.raises(armctl.ConfigError, match=r"planar.toml: name: .* must be a letter"):
        twin.export_twin(config, sim_root=tmp_path / "sim")
    assert not (tmp_path / "sim").exists() and not Path("/tmp/armctl_pwned").exists()


def test_export_refuses_a_folder_outside_the_sim_root_and_a_file_name_that_is_no_identifier(tmp_path: Path) -> None:
    text = (ROOT / "hardware_configs" / "planar_2link.toml").read_text()
    elsewhere, root = tmp_path / "elsewhere", tmp_path / "sim"
    elsewhere.mkdir()
    root.mkdir()
    (root / "planar").symlink_to(elsewhere)  # sim/planar -> a folder outside sim/
    config = tmp_path / "planar.toml"
    config.write_text(text)
    with pytest.raises(armctl.ParameterError, match="outside"):
        twin.export_twin(config, sim_root=root)
    odd = tmp_path / "my arm.toml"
    odd.write_text(text)
    with pytest.raises(armctl.ConfigError, match="the file name 'my arm', which names the twin's folder"):
        twin.export_twin(odd, sim_root=root)
    assert list(elsewhere.iterdir()) == [] and sorted(p.name for p in root.iterdir()) == ["planar"]


def test_export_refuses_to_replace_what_is_not_a_regular_file(tmp_path: Path) -> None:
    import os

    arm = load("planar_2link")
    out = tmp_path / "planar_2link"
    out.mkdir()
    os.mkfifo(out / "scene.xml")
    with pytest.raises(armctl.ParameterError, match="scene.xml: not a regular file"):
        twin.export(arm, out)


@pytest.mark.parametrize("name", ['j"/><bad x="', "a<b&c", "nul\x00", "tool\n"])
def test_an_arm_built_in_python_with_a_hostile_name_is_refused_not_pasted(name: str) -> None:
    import dataclasses

    arm = load("planar_2link")
    joints = (dataclasses.replace(arm.joints[0], name=name), *arm.joints[1:])
    for hostile in (dataclasses.replace(arm, joints=joints), dataclasses.replace(arm, name=name)):
        with pytest.raises(armctl.ParameterError, match="name .* must be"):
            twin.model_xml(hostile)


def test_names_are_quoted_as_xml_attribute_values() -> None:
    assert twin._attr("wx250s") == '"wx250s"'
    assert twin._attr('a"b<c&') == "'a\"b&lt;c&amp;'"


def test_import_armctl_needs_no_mujoco() -> None:
    code = (
        "import sys, armctl, armctl.twin.mjcf, armctl.twin.render, armctl.twin.geometry, armctl.bench.twin, "
        "armctl.dynamics.drives; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported at import time'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_benchmark_sim_reports_numbers() -> None:
    from armctl.bench.twin import benchmark_sim

    report = benchmark_sim(load("wx250s"), sim_seconds=0.5, ticks=50)
    assert report["arm"] == "wx250s" and report["joints"] == 6
    for key in ("real_time_factor", "step_us", "tick_us", "loop_real_time_factor", "gate_us"):
        assert report[key] > 0 and math.isfinite(report[key])
    assert report["real_time_factor"] > 1.0


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _same_text(generated: str, committed: str, where: str) -> None:
    """The same text character for character outside numbers, and numbers equal to 1e-12 relative (the last
    bit of a cosine may differ between libm builds)."""
    assert _NUMBER.split(generated) == _NUMBER.split(committed), f"{where}: the text differs"
    x, y = (np.array(_NUMBER.findall(t), dtype=float) for t in (generated, committed))
    np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15, err_msg=where)


def test_single_arm_xml_is_the_committed_text_and_gravcomp_only_marks_bodies(arm: armctl.Arm) -> None:
    """A golden test of the generator's text (the committed files, written before the body tree could be
    emitted under a prefix): not only equal as XML, but line for line; ``gravcomp`` adds one attribute."""
    committed = (SIM / arm.name / f"{arm.name}.xml").read_text(encoding="utf-8")
    text = twin.model_xml(arm)
    _same_text(text, committed, f"sim/{arm.name}/{arm.name}.xml")
    _same_text(twin.scene_xml(arm), (SIM / arm.name / "scene.xml").read_text(encoding="utf-8"), "scene.xml")
    marked = twin.model_xml(arm, gravcomp=True)
    assert marked.count(' gravcomp="1">') == text.count("<body ") > 0
    assert marked.replace(' gravcomp="1"', "") == text
