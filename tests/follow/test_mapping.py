"""The joint map: by name, sign/scale/offset against hand arithmetic, the gripper by normalised ranges, and the
refusals that name the key (rig pairs and [follow] tables)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from armctl.errors import ConfigError
from armctl.follow.mapping import build_map, load_follow_table
from armctl.rig.rig_file import load_rig
from tests.helpers import ROOT, load

RIG = """name = "pair"
[[arm]]
name = "lead"
file = "{root}/hardware_configs/wx250s.toml"
[[arm]]
name = "fol"
file = "{root}/hardware_configs/vx300s.toml"
[[pair]]
leader = "lead"
follower = "fol"
{extra}
"""


def write_rig(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "rig.toml"
    path.write_text(RIG.format(root=ROOT, extra=extra))
    return path


def test_wx250s_to_vx300s_maps_every_joint_by_name() -> None:
    lead, fol = load("wx250s"), load("vx300s")
    m = build_map(lead, fol)
    q = np.random.default_rng(1).uniform(-1, 1, lead.n)
    for i, name in enumerate(fol.joint_names):
        assert m.joints(q)[i] == q[lead.joint_names.index(name)]


def test_sign_scale_offset_from_a_rig_pair(tmp_path: Path) -> None:
    extra = """[pair.map.waist]
sign = -1
[pair.map.shoulder]
scale = 0.5
offset = 10.0
[pair.map.wrist_rotate]
leader = "forearm_roll"
sign = -1
scale = 2.0
offset = -5.0
"""
    rig = load_rig(write_rig(tmp_path, extra))
    p = rig.pairs[0]
    assert p.name == "fol"
    m = build_map(rig.arm("lead").arm, rig.arm("fol").arm, p.rules)
    q = np.radians([30.0, -20.0, 15.0, 40.0, 5.0, -60.0])
    want = np.radians([-30.0, 0.5 * -20.0 + 10.0, 15.0, 40.0, 5.0, -2.0 * 40.0 - 5.0])  # by hand
    np.testing.assert_allclose(m.joints(q), want, atol=1e-12)


def test_gripper_by_normalised_ranges(tmp_path: Path) -> None:
    extra = """[pair.gripper]
leader = [0.0, 60.0]
follower = [-20.0, 70.0]
"""
    rig = load_rig(write_rig(tmp_path, extra))
    p = rig.pairs[0]
    m = build_map(rig.arm("lead").arm, rig.arm("fol").arm, p.rules, p.leader_gripper, p.follower_gripper)
    deg, rad = math.degrees, math.radians
    assert deg(m.gripper(rad(0.0))) == pytest.approx(-20.0)  # closed → closed
    assert deg(m.gripper(rad(60.0))) == pytest.approx(70.0)  # open → open
    assert deg(m.gripper(rad(15.0))) == pytest.approx(-20.0 + 0.25 * 90.0)  # a quarter open
    assert deg(m.gripper(rad(90.0))) == pytest.approx(70.0)  # beyond open: clipped
    assert deg(m.gripper(rad(-30.0))) == pytest.approx(-20.0)
    assert m.gripper(None) is None
    # by default each arm's own [gripper] closed/open
    lead, fol = load("wx250s"), load("vx300s")
    d = build_map(lead, fol)
    assert d.gripper(lead.gripper.open) == pytest.approx(fol.gripper.open)
    assert d.gripper(lead.gripper.closed) == pytest.approx(fol.gripper.closed)


def test_a_follower_joint_without_a_leader_joint_is_refused_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"map\.waist\.leader.*no leader joint"):
        build_map(load("koch_v1_1_leader"), load("vx300s"))


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ("[pair.map.nope]\nsign = 1", "pair[0].map.nope"),
        ('[pair.map.waist]\nleader = "nope"', "pair[0].map.waist.leader"),
        ("[pair.map.waist]\nsign = 2", "pair[0].map.waist.sign"),
        ("[pair.map.waist]\nscale = 0", "pair[0].map.waist.scale"),
        ("[pair.map.waist]\noffset = nan", "pair[0].map.waist.offset"),
        ("[pair.map.waist]\nspeed = 1", "pair[0].map.waist.speed"),
        ("[pair.gripper]\nleader = [10.0, 10.0]", "pair[0].gripper.leader"),
    ],
)
def test_bad_pair_keys_name_the_key(tmp_path: Path, extra: str, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_rig(write_rig(tmp_path, extra))
    assert key in str(info.value)


def test_follow_table_file(tmp_path: Path) -> None:
    path = tmp_path / "map.toml"
    path.write_text('[follow.map.waist]\nleader = "shoulder_pan"\n')
    lead, fol = load("koch_v1_1_leader"), load("vx300s")
    with pytest.raises(ConfigError, match=r"follow\.map\.shoulder\.leader"):
        load_follow_table(path, lead, fol)
    path.write_text("[nothing]\n")
    with pytest.raises(ConfigError, match="nothing"):
        load_follow_table(path, lead, fol)


def test_a_follow_table_maps_different_models_joint_by_joint(tmp_path: Path) -> None:
    path = tmp_path / "koch_to_vx.toml"
    path.write_text(
        """[follow.map]
waist = { leader = "shoulder_pan" }
shoulder = { leader = "shoulder_lift", sign = -1 }
elbow = { leader = "elbow_flex", offset = 90.0 }
forearm_roll = { leader = "wrist_roll", scale = 0.5 }
wrist_angle = { leader = "wrist_flex" }
wrist_rotate = { leader = "wrist_roll" }
[follow.gripper]
follower = [-20.0, 70.0]
"""
    )
    lead, fol = load("koch_v1_1_leader"), load("vx300s")
    m = load_follow_table(path, lead, fol)
    q = np.radians([10.0, 20.0, 30.0, 40.0, 50.0])  # shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll
    np.testing.assert_allclose(np.degrees(m.joints(q)), [10.0, -20.0, 120.0, 25.0, 40.0, 50.0], atol=1e-12)
    assert m.gripper(lead.gripper.open) == pytest.approx(math.radians(70.0))
