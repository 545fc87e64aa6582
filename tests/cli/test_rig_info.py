"""``armctl info RIG`` shows each leader → follower pair: the per-joint map and the gripper ranges, as follow uses them."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from armctl.cli.rig_cmds import run_rig_info
from armctl.follow.mapping import build_map
from armctl.rig.rig_file import load_rig
from tests.helpers import ROOT

RIGS = ROOT / "hardware_configs" / "rigs"
ALOHA, KOCH = RIGS / "aloha_bimanual.toml", RIGS / "koch_leader_follower.toml"


def _info(path: Path, capsys: pytest.CaptureFixture[str], as_json: bool) -> str:
    assert run_rig_info(argparse.Namespace(config=str(path), json=as_json)) == 0
    return capsys.readouterr().out


def _pair_lines(text: str, heading: str) -> list[str]:
    """The lines of the pair whose heading is ``heading``, up to the next blank line."""
    lines = text.splitlines()
    start = lines.index(heading)
    end = next((k for k in range(start + 1, len(lines)) if not lines[k].strip()), len(lines))
    return lines[start + 1 : end]


@pytest.mark.parametrize("path", [ALOHA, KOCH], ids=["aloha_bimanual", "koch_leader_follower"])
def test_info_json_gives_each_pair_the_map_follow_builds(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = load_rig(path)
    pairs = json.loads(_info(path, capsys, True))["pairs"]
    assert [(p["name"], p["leader"], p["follower"]) for p in pairs] == [
        (p.name, p.leader, p.follower) for p in rig.pairs
    ]
    arms = {a.name: a.arm for a in rig.arms}
    for shown, pair in zip(pairs, rig.pairs):
        leader, follower = arms[pair.leader], arms[pair.follower]
        reference = build_map(leader, follower, pair.rules, pair.leader_gripper, pair.follower_gripper)
        assert list(shown["map"]) == list(follower.joint_names)
        for k, (joint, rule) in enumerate(shown["map"].items()):
            assert leader.joint_names.index(rule["leader"]) == reference.index[k], joint
            assert rule["sign"] * rule["scale"] == pytest.approx(reference.gain[k])
            assert math.radians(rule["offset_deg"]) == pytest.approx(reference.offset[k], abs=1e-12)
        assert reference.leader_gripper is not None and reference.follower_gripper is not None
        np.testing.assert_allclose(np.radians(shown["gripper"]["leader_deg"]), reference.leader_gripper)
        np.testing.assert_allclose(np.radians(shown["gripper"]["follower_deg"]), reference.follower_gripper)


def test_info_prints_a_table_per_pair_after_the_arms(capsys: pytest.CaptureFixture[str]) -> None:
    text = _info(ALOHA, capsys, False)
    assert text.index("arm    right_leader") < text.index("pair: left_leader → left_follower")
    for side in ("left", "right"):
        lines = _pair_lines(text, f"pair: {side}_leader → {side}_follower")
        assert lines[0].split() == ["follower", "joint", "leader", "joint", "sign", "scale", "offset", "[deg]"]
        rows = [line.split() for line in lines[2:-1]]
        assert [r[0] for r in rows] == ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"]
        assert all(r[1] == r[0] and r[2:] == ["+1", "1", "0.00"] for r in rows)  # no [pair.map]: one to one
        # no [pair.gripper]: each arm's own [gripper] closed/open (wx250s and vx300s, in deg)
        assert (
            lines[-1]
            == "gripper [closed, open] [deg]: leader [-21.66, 72.68] → follower [-23.67, 76.33] (the arms' own)"
        )


def test_info_shows_a_pairs_own_map_and_gripper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = tmp_path / "mapped.toml"
    rig.write_text(
        f"""name = "mapped"
[[arm]]
name = "leader"
file = "{(ROOT / "hardware_configs" / "koch_v1_1_leader.toml").as_posix()}"
[[arm]]
name = "follower"
file = "{(ROOT / "hardware_configs" / "koch_v1_1_follower.toml").as_posix()}"
xyz = [0.0, -0.3, 0.0]
[[pair]]
leader = "leader"
follower = "follower"
name = "desk"
[pair.map.wrist_roll]
sign = -1
scale = 0.5
offset = 12.5
[pair.map.wrist_flex]
leader = "elbow_flex"
[pair.gripper]
follower = [10.0, 50.0]
"""
    )
    lines = _pair_lines(_info(rig, capsys, False), "pair desk: leader → follower")
    rows = {line.split()[0]: line.split()[1:] for line in lines[2:-1]}
    assert rows["wrist_roll"] == ["wrist_roll", "-1", "0.5", "12.50"]
    assert rows["wrist_flex"] == ["elbow_flex", "+1", "1", "0.00"]
    assert rows["shoulder_pan"] == ["shoulder_pan", "+1", "1", "0.00"]
    # the leader's range is its own [gripper] (closed -1.83, open 91.67 deg); the follower's is the pair's
    assert lines[-1] == "gripper [closed, open] [deg]: leader [-1.83, 91.67] → follower [10.00, 50.00]"
    shown = json.loads(_info(rig, capsys, True))["pairs"][0]
    assert shown["map"]["wrist_roll"] == {"leader": "wrist_roll", "sign": -1.0, "scale": 0.5, "offset_deg": 12.5}
    assert shown["gripper"] == {
        "leader_deg": pytest.approx([-1.83, 91.67]),
        "follower_deg": pytest.approx([10.0, 50.0]),
    }
