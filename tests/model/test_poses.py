"""Named poses ([poses]): degrees in the file, rad in the API, inside the limits, errors naming the key; the
shipped arms carry the vendors' own sleep poses where a vendor has one."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import armctl
from armctl import ConfigError
from armctl.errors import UsageError
from armctl.model.arm_file import parse_arm
from armctl.model.poses import named_pose, pose_names
from tests.helpers import CONFIGS, load

TWO_JOINTS = """\
name = "test_arm"
dh = "standard"

[[joints]]
name = "j1"
a = 0.1
alpha = 0.0
d = 0.0
lower = -90.0
upper = 90.0
max_velocity = 90.0
home = 10.0

[[joints]]
name = "j2"
a = 0.1
alpha = 0.0
d = 0.0
lower = -45.0
upper = 45.0
max_velocity = 90.0
"""


def parse(poses: str) -> armctl.Arm:
    return parse_arm(tomllib.loads(TWO_JOINTS + "\n[poses]\n" + poses), "arm.toml")


def test_poses_are_degrees_in_the_file_and_radians_in_the_api() -> None:
    arm = parse("sleep = [-90.0, 45]\nready = [30.0, -20.0]\npick-up_2 = [0, 0]")
    assert pose_names(arm) == ("home", "sleep", "ready", "pick-up_2")
    np.testing.assert_array_equal(named_pose(arm, "sleep"), [-math.pi / 2, math.pi / 4])
    np.testing.assert_allclose(named_pose(arm, "ready"), np.radians([30.0, -20.0]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(named_pose(arm, "home"), np.radians([10.0, 0.0]))  # the joints' own home
    assert not arm.poses["sleep"].flags.writeable
    named_pose(arm, "sleep")[0] = 5.0  # a copy: the arm's pose stays
    assert arm.poses["sleep"][0] == -math.pi / 2


def test_an_arm_without_poses_still_knows_home() -> None:
    arm = parse_arm(tomllib.loads(TWO_JOINTS), "arm.toml")
    assert pose_names(arm) == ("home",) and arm.poses == {}


@pytest.mark.parametrize(
    ("poses", "key", "words"),
    [
        ("sleep = [0.0, 50.0]", "poses.sleep[1]", ("j2", "50", "[-45, 45]")),
        ("sleep = [-90.5, 0.0]", "poses.sleep[0]", ("j1", "outside")),
        ("sleep = [0.0]", "poses.sleep", ("2 joint angles", "1 values")),
        ("sleep = 3.0", "poses.sleep", ("2 joint angles",)),
        ("sleep = [0.0, 'x']", "poses.sleep[1]", ("number",)),
        ("sleep = [0.0, nan]", "poses.sleep[1]", ("finite",)),
        ("home = [0.0, 0.0]", "poses.home", ("joints[i].home",)),
        ("2nd = [0.0, 0.0]", "poses.2nd", ("starting with a letter",)),
    ],
)
def test_bad_poses_are_config_errors_naming_the_key(poses: str, key: str, words: tuple[str, ...]) -> None:
    with pytest.raises(ConfigError) as caught:
        parse(poses)
    message = str(caught.value)
    assert caught.value.key == key and "arm.toml" in message, message
    for word in words:
        assert word in message, message


def test_a_pose_exactly_on_a_limit_is_inside() -> None:
    arm = parse("edge = [90.0, -45.0]")
    assert arm.within_limits(named_pose(arm, "edge"), tol=0.0)


def test_an_unknown_pose_name_lists_the_known_ones() -> None:
    with pytest.raises(UsageError, match=r"no pose 'nap'.*home, sleep, ready"):
        named_pose(load("wx250s"), "nap")


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_arm_has_home_sleep_and_ready_inside_its_limits(path) -> None:
    arm = armctl.load_arm(path)
    assert {"home", "sleep", "ready"} <= set(pose_names(arm))
    for name in pose_names(arm):
        assert arm.within_limits(named_pose(arm, name), tol=0.0), name
    assert not np.allclose(named_pose(arm, "sleep"), arm.home), "sleep must differ from home"


# The vendors' own numbers, in rad as they publish them (provenance: hardware_configs/README.md, "Named poses").
INTERBOTIX_SLEEP = {  # interbotix_xsarm_control/config/<arm>.yaml, sleep_positions (arm joints)
    "wx250s": [0.0, -1.80, 1.55, 0.0, 0.8, 0.0],
    "vx300s": [0.0, -1.85, 1.55, 0.0, 0.8, 0.0],
}
ROBOTIS_HOME = [0.0, -1.05, 0.35, 0.70]  # open_manipulator_teleop_keyboard.cpp, "home pose" (key 2)


@pytest.mark.parametrize("name", sorted(INTERBOTIX_SLEEP))
def test_interbotix_sleep_is_the_vendors(name: str) -> None:
    np.testing.assert_allclose(named_pose(load(name), "sleep"), INTERBOTIX_SLEEP[name], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(load(name).home, np.zeros(6))  # Interbotix's home pose is all zeros


def test_open_manipulator_ready_is_robotis_home_pose_and_home_is_its_init_pose() -> None:
    arm = load("open_manipulator_x")
    np.testing.assert_allclose(named_pose(arm, "ready"), ROBOTIS_HOME, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(arm.home, np.zeros(4))  # ROBOTIS "init pose"
