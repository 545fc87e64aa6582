"""The rig's twin: one MuJoCo scene whose sites are the rig's FK, whose arms collide with each other, and pictures.

The reference is the rig's own kinematics (:mod:`armctl.rig.kinematics`, checked there against hand-multiplied
transforms) and the single-arm twin (checked against the DH FK in ``test_mjcf.py``); the scene is written by
different code (MJCF bodies nested as the tree, compiled by MuJoCo).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import armctl  # noqa: E402
from armctl.rig.kinematics import fk_frames  # noqa: E402
from armctl.rig.rig_file import load_rig  # noqa: E402
from armctl.rig.tree import Rig, RigArm  # noqa: E402
from armctl.transforms import pose, rotation_angle  # noqa: E402
from armctl.twin import mjcf  # noqa: E402
from armctl.twin import rig_scene as rs  # noqa: E402
from armctl.twin.geometry import finger_opening  # noqa: E402
from tests.helpers import DATA, ROOT, assert_clean_error, load, read_png, run_armctl  # noqa: E402

RIGS = ROOT / "hardware_configs" / "rigs"
ALOHA, KOCH, RIDING = RIGS / "aloha_bimanual.toml", RIGS / "koch_leader_follower.toml", DATA / "rig_riding.toml"
TOL = 1e-9


def compiled(rig: Rig) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = rs.load_rig_model(rig)
    return model, mujoco.MjData(model)


# --------------------------------------------------------------------------------------------- kinematics


@pytest.mark.parametrize("path", [ALOHA, KOCH, RIDING], ids=lambda p: p.stem)
def test_every_frame_site_is_the_rig_fk(path: Path) -> None:
    """At random joints within the limits, every rig frame (the world, fixed frames, each arm's base, link frames
    and tool, arms riding on arms) is a site whose pose equals the rig's FK to 1e-9 (mj_kinematics, in memory)."""
    rig = load_rig(path)
    model, data = compiled(rig)
    names = rs.rig_frame_names(rig)
    assert set(names) == set(fk_frames(rig, rig.home))
    rng = np.random.default_rng(13)
    worst_pos = worst_rot = 0.0
    for _ in range(60):
        q = rng.uniform(rig.lower, rig.upper)
        rs.set_rig_q(model, data, rig, q)
        expected, sites = fk_frames(rig, q), rs.site_poses(model, data, names)
        for name in names:
            worst_pos = max(worst_pos, float(np.abs(sites[name][:3, 3] - expected[name][:3, 3]).max()))
            worst_rot = max(worst_rot, rotation_angle(sites[name][:3, :3].T @ expected[name][:3, :3]))
    assert worst_pos < TOL, f"position error {worst_pos} m"
    assert worst_rot < TOL, f"rotation error {worst_rot} rad"


def test_an_arm_riding_on_an_arm_moves_with_the_carrier() -> None:
    """Turning only the carrier's waist moves the arms that ride on it, rigidly with it (the sites, not FK)."""
    rig = load_rig(RIDING)
    model, data = compiled(rig)
    waist = rig.joint_names.index("carrier/waist")
    q = np.array(rig.home)
    rs.set_rig_q(model, data, rig, q)
    before = rs.site_poses(model, data, ("carrier/forearm_roll", "rider/tool", "hand/tool", "camera"))
    q[waist] += 0.5
    rs.set_rig_q(model, data, rig, q)
    after = rs.site_poses(model, data, tuple(before))
    relative = [np.linalg.inv(before["carrier/forearm_roll"]) @ before[n] for n in ("rider/tool", "hand/tool")]
    for name, rel in zip(("rider/tool", "hand/tool"), relative):
        assert np.linalg.norm(after[name][:3, 3] - before[name][:3, 3]) > 0.05, f"{name} did not move"
        np.testing.assert_allclose(np.linalg.inv(after["carrier/forearm_roll"]) @ after[name], rel, atol=1e-12)


def test_each_fixed_frame_is_a_camera_looking_along_its_z_axis() -> None:
    """MuJoCo's cameras look along their −z with y up; a frame's camera looks along the frame's +z, y down."""
    rig = load_rig(RIDING)
    model, data = compiled(rig)
    q = rig.lower + 0.3 * (rig.upper - rig.lower)
    rs.set_rig_q(model, data, rig, q)
    mujoco.mj_camlight(model, data)  # cameras are posed after the kinematics
    frames = fk_frames(rig, q)
    assert {model.camera(i).name for i in range(model.ncam)} == {"overview", *(f.name for f in rig.frames)}
    for f in rig.frames:
        R = data.cam_xmat[model.camera(f.name).id].reshape(3, 3)
        np.testing.assert_allclose(R @ [0, 0, -1], frames[f.name][:3, 2], atol=1e-12)  # the view direction
        np.testing.assert_allclose(R @ [0, -1, 0], frames[f.name][:3, 1], atol=1e-12)  # down the picture
        np.testing.assert_allclose(data.cam_xpos[model.camera(f.name).id], frames[f.name][:3, 3], atol=1e-12)


def test_names_are_the_rigs_and_the_home_key_is_the_rigs_home() -> None:
    rig = load_rig(ALOHA)
    model, data = compiled(rig)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    addresses = rs.qpos_addresses(model, rig)
    assert len(set(addresses)) == rig.n
    np.testing.assert_array_equal(data.qpos[addresses], rig.home)
    for a in rig.arms:  # joints, actuators and limits under the arm's name; grippers open, fingers where that puts them
        g = f"{a.name}/{a.arm.gripper.name}"
        assert data.qpos[model.joint(g).qposadr[0]] == a.arm.gripper.open
        assert data.qpos[model.joint(f"{g}_finger_left").qposadr[0]] == finger_opening(a.arm, a.arm.gripper.open)
        for joint, lo, hi, home in zip(a.arm.joints, a.arm.lower, a.arm.upper, a.arm.home):
            name = f"{a.name}/{joint.name}"
            np.testing.assert_array_equal(model.joint(name).range, [lo, hi])
            assert data.ctrl[model.actuator_ctrladr[model.actuator(name).id]] == home  # the position setpoint
    assert model.nactuator == sum(a.arm.n + 1 for a in rig.arms)


def test_one_arm_in_a_rig_is_the_single_arm_twin() -> None:
    """An arm alone on the world at an identity mount compiles to the same bodies, joints, geoms and actuators
    as its single-arm twin (the same emitter, under a prefix)."""
    arm = load("wx250s")
    rig = Rig("alone", (), (RigArm("solo", arm, "world", np.eye(4)),))
    one, twin = rs.load_rig_model(rig), mjcf.load_model(arm)
    bodies = [twin.body(i).name for i in range(1, twin.nbody)]
    for name in bodies:
        a, b = one.body(f"solo/{name}"), twin.body(name)
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.quat, b.quat)
        np.testing.assert_allclose(a.mass, b.mass, rtol=1e-12)
        geoms = [(one, one.body(f"solo/{name}").id), (twin, b.id)]
        sizes = [sorted(tuple(m.geom_size[g]) for g in range(m.ngeom) if m.geom_bodyid[g] == i) for m, i in geoms]
        assert sizes[0] == sizes[1], name
    for i in range(twin.njnt):
        a, b = one.joint(f"solo/{twin.joint(i).name}"), twin.joint(i)
        np.testing.assert_array_equal(a.range, b.range)
        np.testing.assert_array_equal(one.dof_damping[a.dofadr], twin.dof_damping[b.dofadr])
    assert one.nactuator == twin.nactuator
    for i in range(twin.nactuator):
        a, b = one.actuator(f"solo/{twin.actuator(i).name}"), twin.actuator(i)
        np.testing.assert_array_equal(a.gainprm, b.gainprm)
        np.testing.assert_array_equal(a.ctrlrange, b.ctrlrange)


# ------------------------------------------------------------------------------------------------ contacts


def _can_touch(model: mujoco.MjModel, a: int, b: int) -> bool:
    contype, conaffinity = model.geom_contype, model.geom_conaffinity
    return bool(contype[a] & conaffinity[b] or contype[b] & conaffinity[a])


def test_links_of_different_arms_can_touch_links_of_one_arm_cannot() -> None:
    rig = load_rig(ALOHA)
    model, _ = compiled(rig)

    def arm_of(g: int) -> str:
        return model.body(model.geom_bodyid[g]).name.split("/")[0]

    links = [g for g in range(model.ngeom) if "/" in model.body(model.geom_bodyid[g]).name and model.geom_contype[g]]
    assert links
    for a in links:
        for b in links:
            if a < b:
                assert _can_touch(model, a, b) == (arm_of(a) != arm_of(b)), (arm_of(a), arm_of(b))
    for world in (model.geom("floor").id, model.geom("table/box").id):
        assert all(_can_touch(model, world, g) for g in links)


def test_two_arms_in_each_others_way_touch_and_apart_they_do_not() -> None:
    """The ALOHA followers face each other 0.94 m apart: stretched out towards each other (both at zero, each
    reaches past the table's centre) MuJoCo reports contacts between them, and only between them; folded in
    their sleep pose, none (and nothing touches anything)."""
    rig = load_rig(ALOHA)
    model, data = compiled(rig)
    left, right = rig.arm("left_follower"), rig.arm("right_follower")
    stretched = rig.join({"left_follower": np.zeros(6), "right_follower": np.zeros(6)})
    rs.set_rig_q(model, data, rig, stretched)
    mujoco.mj_forward(model, data)
    pairs = rs.contacts_between_arms(model, data)
    assert pairs, "the stretched followers interpenetrate but no contact was reported"
    assert {tuple(sorted(b.split("/")[0] for b in pair)) for pair in pairs} == {("left_follower", "right_follower")}
    apart = rig.join(
        {"left_follower": left.arm.poses["sleep"], "right_follower": right.arm.poses["sleep"]}
        | {a.name: a.arm.poses["sleep"] for a in rig.arms if a.name.endswith("leader")}
    )
    rs.set_rig_q(model, data, rig, apart)
    mujoco.mj_forward(model, data)
    assert rs.contacts_between_arms(model, data) == []
    assert data.ncon == 0, [
        (model.geom(c.geom1).name, model.body(model.geom_bodyid[c.geom2]).name) for c in data.contact
    ]


def test_a_riding_arm_does_not_touch_the_link_it_is_mounted_on_but_touches_other_arms() -> None:
    """The planar arm's first body sits in the ViperX's forearm link (their geoms overlap: negative distance) and
    no contact is reported between the two (MuJoCo's parent filter: the mount is welded to that link); the arm on
    the ViperX's elbow does touch the ViperX's forearm link, which it is not mounted on."""
    rig = load_rig(RIDING)
    model, data = compiled(rig)
    rs.set_rig_q(model, data, rig, rig.home)
    mujoco.mj_forward(model, data)

    def geoms(body: str) -> list[int]:
        return [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(body).id]

    carrier, rider = "carrier/forearm_roll_link", "rider/A_link"
    gap = min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a in geoms(carrier) for b in geoms(rider))
    assert gap < -0.005, f"the test rig's mount does not overlap ({gap} m)"
    pairs = {frozenset(p) for p in rs.contacts_between_arms(model, data)}
    assert frozenset((carrier, rider)) not in pairs
    assert frozenset((carrier, "small/shoulder_link")) in pairs
    excluded = {
        (model.body(sig >> 16).name, model.body(sig & 0xFFFF).name) for sig in model.exclude_signature
    }  # the carrier's column, standing on the table, does not touch it; the riders' first bodies may touch anything
    assert excluded == {("world", "carrier/waist_link"), ("table", "carrier/waist_link")}


# ------------------------------------------------------------------------------------------ limits, names


def test_a_rig_built_in_python_with_a_hostile_name_or_too_many_arms_is_refused() -> None:
    arm = load("planar_2link")
    good = RigArm("a", arm, "world", np.eye(4))
    with pytest.raises(armctl.ParameterError, match="arm name .* must be"):
        rs.rig_scene_xml(Rig("r", (), (dataclasses.replace(good, name='a"/><x'),)))
    many = tuple(RigArm(f"a{i}", arm, "world", pose([0.3 * i, 0.0, 0.0])) for i in range(rs.MAX_ARMS + 1))
    with pytest.raises(armctl.ParameterError, match=f"at most {rs.MAX_ARMS} arms"):
        rs.rig_scene_xml(Rig("r", (), many))
    assert mujoco.MjModel.from_xml_string(rs.rig_scene_xml(Rig("r", (), many[:-1]))).nactuator == 2 * rs.MAX_ARMS
    assert mujoco.MjModel.from_xml_string(rs.rig_scene_xml(Rig("a--b", (), (good,)))).nbody == 4  # not in a comment


def test_gravcomp_marks_exactly_the_moving_bodies() -> None:
    rig = load_rig(RIDING)
    marked = mujoco.MjModel.from_xml_string(rs.rig_scene_xml(rig, gravcomp=True))
    moving = [b for b in range(marked.nbody) if marked.body_weldid[b] == b and b != 0]  # bodies with a joint
    assert moving and all(marked.body_gravcomp[b] == 1 for b in moving)
    assert all(marked.body_gravcomp[b] == 0 for b in range(marked.nbody) if b not in moving)
    assert not np.any(rs.load_rig_model(rig).body_gravcomp)


# ------------------------------------------------------------------------------------------ render, CLI


def test_render_shows_every_arm_move(tmp_path: Path) -> None:
    from armctl.twin.render import render_rig

    rig = load_rig(KOCH)
    try:
        home = read_png(render_rig(rig, rig.home, tmp_path / "home.png", 160, 120))
    except Exception as exc:  # no OpenGL context on this machine (no EGL/OSMesa, no display)
        if "gl" in f"{type(exc).__name__} {exc}".lower() or "context" in str(exc).lower():
            pytest.skip(f"no OpenGL context: {exc}")
        raise
    assert home.std() > 10.0, "blank picture"
    for name in rig.arm_names:  # each arm is in the picture: turning its shoulder changes it
        q = np.array(rig.home)
        q[rig.slices[name].start + 1] += 0.8
        moved = read_png(render_rig(rig, q, tmp_path / f"{name}.png", 160, 120))
        changed = np.any(np.abs(home.astype(int) - moved.astype(int)) > 30, axis=-1).mean()
        assert changed > 0.002, f"{name}: only {changed:.2%} of the pixels change when it moves"


def test_render_and_export_a_rig_from_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "koch.png"
    result = run_armctl("render", str(KOCH), "-o", str(out), "--size", "160", "120")
    if result.returncode != 0 and "render offscreen" in result.stderr:
        pytest.skip(f"no OpenGL context: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    image = read_png(out)
    assert image.shape == (120, 160, 3) and image.std() > 10.0, "blank picture"
    result = run_armctl("twin", "export", str(RIDING), "--sim-root", str(tmp_path / "sim"))
    assert result.returncode == 0, result.stderr
    written = tmp_path / "sim" / "rig_riding" / "scene.xml"
    assert result.stdout.split() == [str(written)]
    assert written.read_text(encoding="utf-8") == rs.rig_scene_xml(load_rig(RIDING))
    assert ET.parse(written).getroot().get("model") == "riding rig"
    assert mujoco.MjModel.from_xml_path(str(written)).nq == mujoco.MjModel.from_xml_string(written.read_text()).nq


def test_bad_rigs_on_the_command_line_are_one_line_and_write_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "r"\n[[frame]]\nname = "t"\nbox = [1, 2]\n[[arm]]\nname = "a"\nfile = "x.toml"\n')
    out = tmp_path / "x.png"
    assert_clean_error(run_armctl("render", str(bad), "-o", str(out)), 2, "bad.toml", "frame[0].box")
    assert_clean_error(run_armctl("twin", "export", str(bad), "--sim-root", str(tmp_path / "sim")), 2, "frame[0].box")
    assert_clean_error(run_armctl("render", str(KOCH), "--q", "0", "-o", str(out)), 2, "--q needs 10 angles")
    assert_clean_error(run_armctl("render", str(KOCH), "--camera", "ceiling", "-o", str(out)), 2, "overview, desk")
    assert not out.exists() and not (tmp_path / "sim").exists()
