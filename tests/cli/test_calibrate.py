"""Calibration you can trust and see: ``calibrate`` refuses a zero pose far from the nominal zero ticks (a slumped
arm) unless forced, ``info`` shows the calibration file a connect would load and its offsets, and an error the
calibration causes says so."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from armctl.dynamixel.calibration import MAX_ZERO_OFFSET, offset_problems, zero_offsets
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus
from tests.helpers import ROOT, assert_clean_error, load, stderr_lines
from tests.helpers import run_armctl as run

OMX = ROOT / "hardware_configs" / "open_manipulator_x.toml"
TICKS_PER_DEG = 4096 / 360.0
# the slumped arm: joint2 55 deg and joint4 113 deg away from the zero pose
SLUMPED = {11: 2048, 12: 2048 + round(55 * TICKS_PER_DEG), 13: 2048, 14: 2048 + round(113 * TICKS_PER_DEG)}
POSED = {11: 2048, 12: 2048 + round(3 * TICKS_PER_DEG), 13: 2048 - round(2 * TICKS_PER_DEG), 14: 2060}


@pytest.fixture
def omx_bus():
    with VirtualBus.from_arm(load("open_manipulator_x")) as bus:
        yield bus
        assert bus.thread_error is None


@pytest.fixture
def omx_config(tmp_path: Path) -> Path:
    config = tmp_path / "omx.toml"
    shutil.copy(OMX, config)
    return config


def pose(bus: VirtualBus, ticks: dict[int, int]) -> None:
    for servo_id, tick in ticks.items():
        bus.set_present_position_tick(servo_id, tick)


def calibrate(config: Path, bus: VirtualBus, *flags: str):
    return run("calibrate", str(config), "--port", bus.port, "--yes", *flags)


def test_offsets_beyond_the_stated_angle_are_problems_and_within_it_are_not() -> None:
    smap = ServoMap.from_arm(load("open_manipulator_x"))
    assert abs(zero_offsets(smap, SLUMPED)[12] - 55 / 180 * 3.141592653589793) < 1e-3
    problems = offset_problems(smap, SLUMPED)
    assert [p.split(" reads")[0] for p in problems] == ["servo 12 (joint2)", "servo 14 (joint4)"]
    assert offset_problems(smap, POSED) == []
    edge = {12: 2048 + int(MAX_ZERO_OFFSET / (2 * 3.141592653589793) * 4096)}  # just inside the limit
    assert offset_problems(smap, edge) == []
    assert offset_problems(smap, {12: edge[12] + 2}) != []


def test_calibrate_refuses_a_slumped_arm_and_writes_nothing(omx_config: Path, omx_bus: VirtualBus) -> None:
    pose(omx_bus, SLUMPED)
    result = calibrate(omx_config, omx_bus)
    assert_clean_error(result, 2, "not recording", "servo 12 (joint2)", "+55.0 deg", "20 deg", "--force")
    assert "servo 14 (joint4)" in stderr_lines(result.stderr)[0]
    assert "55.0" in result.stdout  # the offsets table is shown, so the user sees which joint is off
    assert not (omx_config.parent / "omx.calibration.json").exists()
    assert all(omx_bus.servo(i).read("Torque Enable") == 0 for i in SLUMPED)


def test_force_records_it_with_warnings(omx_config: Path, omx_bus: VirtualBus) -> None:
    pose(omx_bus, SLUMPED)
    result = calibrate(omx_config, omx_bus, "--force")
    assert result.returncode == 0, result.stderr
    assert "warning: servo 12 (joint2)" in result.stderr and "outside Position mode" in result.stderr
    assert (omx_config.parent / "omx.calibration.json").exists()


def test_a_good_pose_is_recorded_without_warnings(omx_config: Path, omx_bus: VirtualBus) -> None:
    pose(omx_bus, POSED)
    result = calibrate(omx_config, omx_bus)
    assert result.returncode == 0 and result.stderr == "", result.stderr


def test_info_shows_the_calibration_file_and_its_offsets(omx_config: Path, omx_bus: VirtualBus) -> None:
    result = run("info", str(omx_config))
    assert "calibration: none" in result.stdout
    assert json.loads(run("info", str(omx_config), "--json").stdout)["calibration"] is None
    pose(omx_bus, POSED)
    assert calibrate(omx_config, omx_bus).returncode == 0
    path = omx_config.parent / "omx.calibration.json"
    text = run("info", str(omx_config)).stdout
    assert f"calibration: {path}" in text
    row = next(line for line in text.splitlines() if line.split()[:2] == ["12", "joint2"])
    assert float(row.split()[-1]) == pytest.approx(34 * 360 / 4096, abs=1e-3)  # degrees at the servo
    data = json.loads(run("info", str(omx_config), "--json").stdout)["calibration"]
    assert data["file"] == str(path)
    offsets = {s["id"]: s["offset_deg"] for s in data["servos"]}
    assert offsets[12] == pytest.approx(3.0, abs=0.05) and offsets[13] == pytest.approx(-2.0, abs=0.05)


def test_a_limit_pushed_out_by_the_calibration_says_the_calibration_is_the_cause(
    omx_config: Path, omx_bus: VirtualBus
) -> None:
    pose(omx_bus, SLUMPED)
    assert calibrate(omx_config, omx_bus, "--force").returncode == 0
    pose(omx_bus, {i: 2048 for i in SLUMPED})
    result = run("go", str(omx_config), "home", "--backend", "dynamixel", "--port", omx_bus.port)
    assert_clean_error(result, 1, "omx.calibration.json", "zero pose", f"armctl calibrate {omx_config}")
