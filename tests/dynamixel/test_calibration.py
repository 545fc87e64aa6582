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


def test_saving_is_atomic_with_a_unique_temporary_file_and_failures_are_config_errors(tmp_path, monkeypatch):
    import os

    arm = load("wx250s")
    calibration = _calibrated(arm, {2: 2051})
    path = tmp_path / "wx250s.calibration.json"
    (tmp_path / "wx250s.calibration.json.tmp").write_text("another calibration's temporary file")
    calibration.save(path)
    assert Calibration.load(path) == calibration
    assert (tmp_path / "wx250s.calibration.json.tmp").read_text() == "another calibration's temporary file"
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    calibration.save(path)
    assert len(synced) >= 1  # the temporary file, before the rename
    with pytest.raises(ConfigError, match="cannot write"):
        calibration.save(tmp_path / "missing_dir" / "x.calibration.json")
    os.mkfifo(tmp_path / "fifo.json")
    with pytest.raises(ConfigError, match="not a regular file"):
        calibration.save(tmp_path / "fifo.json")
    with pytest.raises(ConfigError, match="not a regular file"):
        Calibration.load(tmp_path / "fifo.json")
    bom = tmp_path / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf" + calibration.to_json().encode())
    assert Calibration.load(bom) == calibration
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ConfigError, match="deep.json"):
        Calibration.load(deep)


@pytest.mark.parametrize("name", ["../../x", "a/b", "left side", ""])
def test_a_calibration_name_must_be_an_identifier(tmp_path, name):
    if not name:
        assert calibration_path(tmp_path / "wx250s.toml", name).name == "wx250s.calibration.json"
        return
    with pytest.raises(armctl.ParameterError, match="calibration name"):
        calibration_path(tmp_path / "wx250s.toml", name)
