"""Tests of armctl.dynamixel.calibration: the calibration file next to an arm description, and its checks."""

from __future__ import annotations

import dataclasses
import json

import pytest

import armctl
from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.calibration import Calibration, calibration_path, load_calibration
from armctl.dynamixel.servo_map import ServoMap
from armctl.errors import ConfigError
from tests.helpers import ROOT, load


def _calibrated(arm, zero_ticks, firmware=48):
    smap = ServoMap.from_arm(arm)
    identities = {c.servo_id: (c.model.model_number, firmware) for c in smap.channels}
    return Calibration.record(arm, smap, zero_ticks, identities, port="/dev/ttyTEST")


def test_calibration_file_round_trip_and_errors(tmp_path):
    arm = load("wx250s")
    config = tmp_path / "wx250s.toml"
    config.write_text((ROOT / "hardware_configs" / "wx250s.toml").read_text())
    arm = armctl.load_arm(config)
    assert load_calibration(arm) is None
    path = calibration_path(config)
    assert path.name == "wx250s.calibration.json" and calibration_path(config, "left").name == (
        "wx250s.left.calibration.json"
    )
    calibration = _calibrated(arm, {2: 2051, 3: 2040})
    calibration.save(path)
    loaded, where = load_calibration(arm)
    assert loaded == calibration and where == path
    assert DynamixelBackend(arm).servo_map.channel(3).zero_tick == 2040  # found next to the config
    assert DynamixelBackend(arm, calibration_file=False).servo_map.channel(3).zero_tick == 2048
    data = json.loads(path.read_text())
    data["servos"][0]["zero_tick"] = "2051"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"servos\[0\]\.zero_tick: must be an integer"):
        Calibration.load(path)
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        Calibration.load(path)
    other = dataclasses.replace(calibration, arm="other")
    problems = other.check(arm, ServoMap.from_arm(arm), {2: (1020, 48)})
    assert any("recorded for arm 'other'" in p for p in problems)
