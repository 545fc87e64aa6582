"""The installed ``armctl`` command, run as a user would: exit codes, JSON keys, one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import ROOT, assert_clean_error, load
from tests.helpers import run_armctl as armctl

WX = str(ROOT / "hardware_configs" / "wx250s.toml")
OMX = str(ROOT / "hardware_configs" / "open_manipulator_x.toml")


def test_info_lists_the_dh_table_in_degrees() -> None:
    result = armctl("info", WX)
    assert result.returncode == 0, result.stderr
    assert "alpha [deg]" in result.stdout and "shoulder" in result.stdout and "2+3 XM430-W350" in result.stdout
    data = json.loads(armctl("info", WX, "--json").stdout)
    assert data["n"] == 6 and data["joints"][1]["servo"]["ids"] == [2, 3]


def test_fk_json() -> None:
    result = armctl("fk", WX, "--q", "0", "0", "0", "0", "0", "0", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data) == {"xyz", "rpy_deg", "matrix"}
    assert data["xyz"] == pytest.approx([0.458325, 0.0, 0.36065], abs=1e-9)
    q = np.radians([10, -20, 30, 40, -50, 60])
    assert np.array(data["matrix"]).shape == (4, 4)
    data = json.loads(armctl("fk", WX, "--q", *map(str, np.degrees(q)), "--json").stdout)
    assert np.array(data["matrix"]) == pytest.approx(load("wx250s").fk(q), abs=1e-12)


def test_ik_json_round_trip() -> None:
    arm = load("wx250s")
    q = np.radians([20, -10, 15, 30, 40, -25])
    T = arm.fk(q)
    from armctl.transforms import rpy_from_matrix

    rpy = np.degrees(rpy_from_matrix(T[:3, :3]))
    result = armctl("ik", WX, "--xyz", *map(str, T[:3, 3]), "--rpy", *map(str, rpy), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert {"success", "status", "q_deg", "pos_err_m", "rot_err_deg"} <= set(data)
    assert data["success"] is True and data["status"] == "converged"
    assert arm.fk(np.radians(data["q_deg"])) == pytest.approx(T, abs=1e-5)


def test_ik_position_only_on_a_four_joint_arm() -> None:
    result = armctl("ik", OMX, "--xyz", "0.2", "0.05", "0.15", "--json")
    data = json.loads(result.stdout)
    assert result.returncode == 0 and data["success"]
    assert load("open_manipulator_x").fk(np.radians(data["q_deg"]))[:3, 3] == pytest.approx([0.2, 0.05, 0.15], abs=1e-5)


def test_unreachable_ik_exits_1_with_the_reason() -> None:
    result = armctl("ik", WX, "--xyz", "3", "0", "0")
    assert_clean_error(result, 1, "unreachable")
    data = json.loads(armctl("ik", WX, "--xyz", "3", "0", "0", "--json").stdout)
    assert data["success"] is False and data["status"] == "unreachable"
    assert math.isfinite(data["pos_err_m"]) and data["pos_err_m"] > 2.0


def test_usage_and_config_errors_exit_2_in_one_line(tmp_path: Path) -> None:
    assert_clean_error(armctl("fk", WX, "--q", "1", "2"), 2, "--q needs 6 angles")
    assert_clean_error(armctl("fk", str(tmp_path / "missing.toml")), 2, "missing.toml", "no such file")
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(WX).read_text().replace("upper = 114.0", "upper = -114.0"))
    assert_clean_error(armctl("fk", str(bad)), 2, "bad.toml", "joints[1].upper")
    assert_clean_error(armctl("ik", WX), 2, "--xyz")
    assert_clean_error(armctl("nonsense"), 2)


def test_twin_export_writes_the_scene_and_render_writes_a_png(tmp_path: Path) -> None:
    result = armctl("twin", "export", OMX, "--sim-root", str(tmp_path))
    assert result.returncode == 0, result.stderr
    scene = tmp_path / "open_manipulator_x" / "scene.xml"
    assert scene.exists() and (tmp_path / "open_manipulator_x" / "open_manipulator_x.xml").exists()
    assert scene.read_text() == (ROOT / "sim" / "open_manipulator_x" / "scene.xml").read_text()
    out = tmp_path / "pose.png"
    result = armctl("render", OMX, "--q", "10", "-20", "30", "0", "-o", str(out), "--size", "64", "48")
    if result.returncode != 0 and "cannot render" in result.stderr:
        pytest.skip(f"no OpenGL context here: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_clean_error(armctl("render", OMX, "--q", "500", "0", "0", "0"), 2, "outside the joint limits")


def test_bench_prints_one_json_object_and_refuses_bad_sizes() -> None:
    planar = str(ROOT / "hardware_configs" / "planar_2link.toml")
    result = armctl("bench", planar, "--targets", "5", "--no-peer", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert list(data) == ["kinematics"]  # only the section asked for (kinematics is the default)
    (row,) = data["kinematics"]["arms"]
    assert row["name"] == "planar_2link" and row["n_joints"] == 2 and data["kinematics"]["peer"]["available"] is False
    assert_clean_error(armctl("bench", planar, "--targets", "0"), 2, "--targets", "integer 1 to 1000000")
