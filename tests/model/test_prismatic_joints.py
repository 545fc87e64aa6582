"""Prismatic joints in an arm description: ``type = "prismatic"``, values in mm (limits, home, poses), mm/s and
mm/s², the servo's ``lead_mm``; every malformed value is one ConfigError naming the key."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl import ConfigError
from armctl.model.arm import MM_PER_DEG, JointType

RAIL = """\
name = "rail_arm"
dh = "standard"

[[joints]]
name = "slide"
type = "prismatic"
a = 0.0
alpha = 0.0
d = 0.05
theta_offset = 30.0
lower = -100.0
upper = 400.0
max_velocity = 50.0
home = 120.0
{slide_extra}
[joints.servo]
id = 1
model = "XM430-W350"
operating_mode = "extended_position"
{servo_extra}

[[joints]]
name = "turn"
a = 0.2
alpha = 0.0
d = 0.0
lower = -90.0
upper = 90.0
max_velocity = 60.0
{turn_extra}

[poses]
sleep = [{sleep}, 10.0]
"""


def write(tmp_path: Path, **parts: str) -> Path:
    values = {"slide_extra": "", "servo_extra": "lead_mm = 8.0", "turn_extra": "", "sleep": "-100.0"}
    values.update(parts)
    path = tmp_path / "rail_arm.toml"
    path.write_text(RAIL.format(**values))
    return path


def test_a_prismatic_joint_reads_in_mm_and_is_held_in_metres(tmp_path: Path) -> None:
    arm = armctl.load_arm(write(tmp_path))
    slide, turn = arm.joints
    assert slide.type is JointType.PRISMATIC and slide.prismatic and turn.type is JointType.REVOLUTE
    assert (slide.lower, slide.upper, slide.home) == (-0.1, 0.4, 0.12)
    assert slide.max_velocity == 0.05 and slide.max_acceleration == pytest.approx(0.2)  # default 4 × v
    assert slide.d == 0.05 and slide.theta_offset == pytest.approx(math.radians(30.0))  # the row: m, deg
    assert slide.servo is not None and slide.servo.lead == pytest.approx(0.008)
    assert turn.servo is None and turn.upper == pytest.approx(math.radians(90.0))
    np.testing.assert_allclose(arm.poses["sleep"], [-0.1, math.radians(10.0)])
    assert arm.units == ("mm", "deg")
    np.testing.assert_allclose(arm.display_scale, [1000.0, 180.0 / math.pi])
    np.testing.assert_allclose(arm.per_radian, [MM_PER_DEG, 1.0])
    assert arm.prismatic.tolist() == [True, False] and not arm.prismatic.flags.writeable


@pytest.mark.parametrize(
    ("parts", "key", "words"),
    [
        ({"servo_extra": ""}, "joints[0].servo.lead_mm", "required for a prismatic joint"),
        ({"servo_extra": "lead_mm = 0.0"}, "joints[0].servo.lead_mm", "must be in [0.1, 1000] mm"),
        ({"servo_extra": "lead_mm = nan"}, "joints[0].servo.lead_mm", "finite"),
        ({"servo_extra": 'lead_mm = "8"'}, "joints[0].servo.lead_mm", "number"),
        (
            {"turn_extra": '[joints.servo]\nid = 2\nmodel = "XM430-W350"\nlead_mm = 8.0'},
            "joints[1].servo.lead_mm",
            "only a prismatic joint's servo",
        ),
        ({"slide_extra": "max_acceleration = -5.0"}, "joints[0].max_acceleration", "mm/s²"),
        ({"sleep": "-150.0"}, "poses.sleep[0]", "slide at -150 mm is outside its limits [-100, 400] mm"),
    ],
)
def test_a_bad_prismatic_value_names_its_key(tmp_path: Path, parts: dict[str, str], key: str, words: str) -> None:
    with pytest.raises(ConfigError, match=rf": {re.escape(key)}: .*{re.escape(words)}"):
        armctl.load_arm(write(tmp_path, **parts))


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ('type = "prismatic"', 'type = "linear"', "joints[0].type", "unknown value 'linear'"),
        ("upper = 400.0", "upper = 20000.0", "joints[0].upper", "must be in [-10000, 10000] mm"),
        (
            "lower = -100.0\nupper = 400.0",
            "lower = -6000.0\nupper = 6000.0",
            "joints[0].upper",
            "range 12000 mm exceeds 10000 mm of travel",
        ),
        ("upper = 400.0", "upper = -100.0", "joints[0].upper", "must be greater than lower (-100 ≥ -100 mm)"),
        ("home = 120.0", "home = 500.0", "joints[0].home", "500 mm is outside [-100, 400] mm"),
        ("max_velocity = 50.0\nhome", "max_velocity = 0.0\nhome", "joints[0].max_velocity", "mm/s"),
    ],
)
def test_prismatic_limits_are_bounded_in_mm(tmp_path: Path, old: str, new: str, key: str, words: str) -> None:
    path = write(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=rf": {re.escape(key)}: .*{re.escape(words)}"):
        armctl.load_arm(path)


def test_a_gripper_servo_has_no_lead(tmp_path: Path) -> None:
    path = write(tmp_path)
    path.write_text(
        path.read_text()
        + '\n[gripper]\nopen = 30.0\nclosed = -10.0\n[gripper.servo]\nid = 9\nmodel = "XL430-W250"\nlead_mm = 2.0\n'
    )
    with pytest.raises(ConfigError, match=r": gripper\.servo\.lead_mm: only a prismatic joint's servo"):
        armctl.load_arm(path)
