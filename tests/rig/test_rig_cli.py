"""``armctl info|fk|ik RIG`` end to end: the rig's tables, every frame's pose, several goals at once, clean errors."""

from __future__ import annotations

import json

import numpy as np

from armctl.rig.kinematics import fk_end_effectors
from armctl.rig.rig_file import load_rig
from tests.helpers import assert_clean_error, run_armctl
from tests.rig.sample_rigs import CONFIGS

ALOHA = CONFIGS / "rigs" / "aloha_bimanual.toml"
KOCH = CONFIGS / "rigs" / "koch_leader_follower.toml"


def test_info_lists_frames_arms_and_pairs() -> None:
    result = run_armctl("info", str(ALOHA), "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert [a["arm"] for a in info["arms"]] == ["vx300s", "vx300s", "wx250s", "wx250s"]
    assert info["n"] == 24 and info["pairs"][0]["leader"] == "left_leader"
    assert info["pairs"][0]["follower"] == "left_follower"
    np.testing.assert_allclose(info["frames"][0]["xyz_m"], [0.0, 0.0, 0.75])
    text = run_armctl("info", str(ALOHA))
    assert text.returncode == 0 and "right_follower" in text.stdout and "left_leader → left_follower" in text.stdout


def test_fk_gives_every_frame_as_the_library_does() -> None:
    rig = load_rig(KOCH)
    q_deg = np.linspace(-20.0, 25.0, rig.n)
    result = run_armctl("fk", str(KOCH), "--q", *(f"{v:.6f}" for v in q_deg), "--json")
    assert result.returncode == 0, result.stderr
    frames = json.loads(result.stdout)
    tools = fk_end_effectors(rig, np.radians(np.round(q_deg, 6)))
    for name, T in tools.items():
        np.testing.assert_allclose(frames[f"{name}/tool"]["matrix"], T, atol=1e-12)


def test_ik_reaches_two_goals_at_once() -> None:
    rig = load_rig(KOCH)
    tools = fk_end_effectors(rig, rig.home + 0.2)
    args = [w for name in ("leader", "follower") for w in ("--goal", name, *(f"{v:.9f}" for v in tools[name][:3, 3]))]
    result = run_armctl("ik", str(KOCH), *args, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["success"] and max(report["pos_err_m"].values()) < 1e-6
    reached = fk_end_effectors(rig, np.radians(report["q_deg"]))
    for name in ("leader", "follower"):
        np.testing.assert_allclose(reached[name][:3, 3], tools[name][:3, 3], atol=1e-6)


def test_bad_rig_commands_are_one_clean_line() -> None:
    assert_clean_error(run_armctl("ik", str(KOCH), "--goal", "nobody", "1", "2", "3"), 2, "--goal", "leader")
    assert_clean_error(run_armctl("ik", str(KOCH)), 2, "--goal")
    assert_clean_error(run_armctl("fk", str(KOCH), "--q", "1", "2"), 2, "10 angles")
    result = run_armctl("ik", str(KOCH), "--goal", "leader", "5", "0", "0")
    assert result.returncode == 1 and "not reached" in result.stderr and "Traceback" not in result.stderr
