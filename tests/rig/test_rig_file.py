"""Rig files: the examples load; every malformed rig is one ConfigError naming the rig file and the key."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.errors import ConfigError
from armctl.rig.rig_file import load_rig
from tests.rig.sample_rigs import CONFIGS, EXAMPLE_RIGS, nested_tables, rig_text


def test_the_example_rigs_load() -> None:
    assert {p.stem for p in EXAMPLE_RIGS} >= {"aloha_bimanual", "koch_leader_follower"}
    aloha = load_rig(CONFIGS / "rigs" / "aloha_bimanual.toml")
    assert [a.arm.name for a in aloha.arms] == ["vx300s", "vx300s", "wx250s", "wx250s"]
    assert [(p.leader, p.follower) for p in aloha.pairs] == [
        ("left_leader", "left_follower"),
        ("right_leader", "right_follower"),
    ]
    assert aloha.n == 24 and aloha.joint_names[0] == "left_follower/waist"
    right = aloha.arm("right_follower")
    np.testing.assert_allclose(right.mount[:3, 3], [0.469, 0.0, 0.0])
    np.testing.assert_allclose(right.mount[:3, :3], [[-1, 0, 0], [0, -1, 0], [0, 0, 1]], atol=1e-15)


def test_arm_files_are_relative_to_the_rig_file(tmp_path: Path) -> None:
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "two.toml").write_text((CONFIGS / "planar_2link.toml").read_text(), encoding="utf-8")
    path = tmp_path / "rig.toml"
    path.write_text(rig_text({"name": "r"}, arm=[{"name": "a", "file": "arms/two.toml"}]), encoding="utf-8")
    assert load_rig(path).arm("a").arm.name == "planar_2link"


def _edit(tables: dict[str, list[dict[str, Any]]], kind: str, i: int, **changes: Any) -> None:
    for key, value in changes.items():
        if value is None:
            tables[kind][i].pop(key, None)
        else:
            tables[kind][i][key] = value


# (what, edits as (kind, index, {key: value (None: delete)}), the key the error names, words in the message)
CASES: list[tuple[str, list[tuple[str, int, dict[str, Any]]], str, str]] = [
    ("cycle of two frames", [("frame", 0, {"parent": "mount"})], "frame[0].parent", "cycle"),
    ("a frame its own parent", [("frame", 2, {"parent": "mount"})], "frame[2].parent", "cycle: mount → mount"),
    ("cycle through an arm", [("arm", 0, {"parent": "camera"})], "frame[1].parent", "camera → small → big → camera"),
    ("unknown parent", [("arm", 2, {"parent": "shelf"})], "arm[2].parent", "unknown parent 'shelf'"),
    ("an arm as a parent", [("frame", 2, {"parent": "big"})], "frame[2].parent", "is an arm"),
    ("no such arm frame", [("frame", 1, {"parent": "small/wrist"})], "frame[1].parent", "has no frame 'wrist'"),
    ("no such arm", [("frame", 1, {"parent": "tiny/tool"})], "frame[1].parent", "no arm named 'tiny'"),
    ("duplicate frame names", [("frame", 2, {"name": "table"})], "frame[2].name", "already the name of frame[0]"),
    ("an arm named as a frame", [("arm", 1, {"name": "camera"})], "arm[1].name", "already"),
    ("a node named world", [("frame", 0, {"name": "world"})], "frame[0].name", "root"),
    ("a bad name", [("arm", 0, {"name": "left/arm"})], "arm[0].name", "must be"),
    ("missing arm file", [("arm", 1, {"file": "/nonexistent/arm.toml"})], "arm[1].file", "no arm description"),
    ("arm file missing", [("arm", 1, {"file": None})], "arm[1].file", "missing required key"),
    ("xyz of two numbers", [("arm", 0, {"xyz": [0.1, 0.2]})], "arm[0].xyz", "3 numbers"),
    ("rpy not a number", [("frame", 1, {"rpy": [0.0, "90", 0.0]})], "frame[1].rpy[1]", "must be a number"),
    ("xyz not an array", [("frame", 0, {"xyz": 0.5})], "frame[0].xyz", "3 numbers"),
    ("a mount far away", [("arm", 2, {"xyz": [1000.0, 0.0, 0.0]})], "arm[2].xyz", "farther than"),
    ("rpy in radians × 100", [("arm", 2, {"rpy": [0.0, 0.0, 720.0]})], "arm[2].rpy", "deg"),
    ("an unknown key", [("frame", 0, {"colour": "oak"})], "frame[0].colour", "unknown key"),
    ("a box of two sizes", [("frame", 0, {"box": [1.0, 0.8]})], "frame[0].box", "3 numbers"),
    ("a box of no height", [("frame", 0, {"box": [1.0, 0.8, 0.0]})], "frame[0].box", "from 0.001 to 10 m"),
    ("a box in millimetres", [("frame", 0, {"box": [1200.0, 800.0, 750.0]})], "frame[0].box", "in metres"),
    ("a box size not a number", [("frame", 2, {"box": [1.0, "0.8", 0.7]})], "frame[2].box[1]", "must be a number"),
    ("a box on an arm", [("arm", 0, {"box": [1.0, 0.8, 0.7]})], "arm[0].box", "unknown key"),
]


@pytest.mark.parametrize(("what", "edits", "key", "words"), CASES, ids=[c[0] for c in CASES])
def test_malformed_rigs_name_the_file_and_key(
    tmp_path: Path, what: str, edits: list[tuple[str, int, dict[str, Any]]], key: str, words: str
) -> None:
    tables = copy.deepcopy(nested_tables())
    for kind, i, changes in edits:
        _edit(tables, kind, i, **changes)
    path = tmp_path / "bad.toml"
    path.write_text(rig_text({"name": "bad"}, **tables), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_rig(path)
    assert caught.value.key == key, str(caught.value)
    assert str(path) in str(caught.value) and words in str(caught.value), str(caught.value)
    assert "\n" not in str(caught.value)


def test_an_invalid_arm_file_names_the_rig_key_and_the_arm_file(tmp_path: Path) -> None:
    arm = tmp_path / "broken_arm.toml"
    arm.write_text('name = "x"\ndh = "standard"\n', encoding="utf-8")
    path = tmp_path / "rig.toml"
    path.write_text(rig_text({"name": "r"}, arm=[{"name": "a", "file": "broken_arm.toml"}]), encoding="utf-8")
    with pytest.raises(ConfigError, match="invalid arm description") as caught:
        load_rig(path)
    assert caught.value.key == "arm[0].file" and str(arm) in str(caught.value) and "joints" in str(caught.value)


@pytest.mark.parametrize(
    ("top", "arrays", "key", "words"),
    [
        ({"name": "r"}, {}, "arm", "at least one [[arm]]"),
        ({}, {"arm": [{"name": "a", "file": str(CONFIGS / "planar_2link.toml")}]}, "name", "missing required key"),
        ({"name": "r", "owner": "me"}, {"arm": [{"name": "a", "file": "x"}]}, "owner", "unknown key"),
    ],
)
def test_malformed_top_level(tmp_path: Path, top: dict[str, Any], arrays: dict[str, Any], key: str, words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(rig_text(top, **arrays), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_rig(path)
    assert caught.value.key == key and words in str(caught.value), str(caught.value)


def _two_arms(pair: dict[str, str]) -> str:
    arm = str(CONFIGS / "planar_2link.toml")
    return rig_text({"name": "r"}, arm=[{"name": "a", "file": arm}, {"name": "b", "file": arm}], pair=[pair])


@pytest.mark.parametrize(
    ("pair", "key", "words"),
    [
        ({"leader": "a", "follower": "c"}, "pair[0].follower", "not an arm"),
        ({"leader": "z", "follower": "b"}, "pair[0].leader", "not an arm"),
        ({"leader": "a", "follower": "a"}, "pair[0].follower", "cannot follow itself"),
        ({"leader": "a"}, "pair[0].follower", "missing required key"),
    ],
)
def test_malformed_pairs(tmp_path: Path, pair: dict[str, str], key: str, words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_two_arms(pair), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_rig(path)
    assert caught.value.key == key and words in str(caught.value), str(caught.value)


def test_a_missing_rig_file_names_it(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="missing.toml"):
        load_rig(tmp_path / "missing.toml")


def test_a_rig_file_is_told_from_an_arm_description() -> None:
    from armctl.rig.rig_file import is_rig_file

    assert all(is_rig_file(p) for p in EXAMPLE_RIGS)
    assert not is_rig_file(CONFIGS / "wx250s.toml")


def test_a_frame_may_carry_a_box_in_metres(tmp_path: Path) -> None:
    tables = copy.deepcopy(nested_tables())
    tables["frame"][0]["box"] = [1.2, 0.8, 0.7]
    path = tmp_path / "boxed.toml"
    path.write_text(rig_text({"name": "boxed"}, **tables), encoding="utf-8")
    rig = load_rig(path)
    np.testing.assert_array_equal(rig.frames[0].box, [1.2, 0.8, 0.7])
    assert rig.frames[1].box is None and not rig.frames[0].box.flags.writeable
