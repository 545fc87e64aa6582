"""Arm descriptions: every shipped file loads and says where its numbers come from; malformed files never
produce an Arm, and the ConfigError names the file and the key path."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl import ConfigError
from armctl.model.arm_file import ACCELERATION_RANGE, MAX_ANGLE, MAX_LENGTH, MIN_RANGE, VELOCITY_RANGE
from tests.helpers import CONFIGS, ROOT

VALID = """\
name = "test_arm"
dh = "standard"

[[joints]]
name = "j1"
a = 0.0
alpha = -90.0
d = 0.1
lower = -90.0
upper = 90.0
max_velocity = 90.0
[joints.servo]
id = 1
model = "XM430-W350"

[[joints]]
name = "j2"
a = 0.2
alpha = 0.0
d = 0.0
theta_offset = 10.0
lower = -45.0
upper = 45.0
max_velocity = 60.0
[joints.servo]
id = 2
model = "XM430-W350"
direction = -1

[tool]
xyz = [0.05, 0.0, 0.0]
rpy = [0.0, 90.0, 0.0]
"""


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_config_loads_and_names_its_sources(path: Path) -> None:
    arm = armctl.load_arm(path)
    assert arm.n >= 1 and arm.name  # a one-axis rail (linear_rail) is an arm of one joint
    assert arm.source.strip(), f"{path.name} must say where its numbers come from (key 'source')"
    assert np.all(arm.lower < arm.upper) and arm.within_limits(arm.home)
    assert arm.tool.shape == (4, 4) and arm.base.shape == (4, 4)
    assert not arm.lower.flags.writeable, "the Arm must be immutable"


def test_hardware_configs_readme_covers_every_arm() -> None:
    readme = (ROOT / "hardware_configs" / "README.md").read_text()
    for path in CONFIGS:
        assert path.name in readme or path.stem in readme, f"hardware_configs/README.md does not mention {path.name}"


def test_valid_example_in_si_units(tmp_path: Path) -> None:
    path = tmp_path / "arm.toml"
    path.write_text(VALID)
    arm = armctl.load_arm(path)
    assert arm.joint_names == ("j1", "j2")
    assert arm.lower[1] == pytest.approx(math.radians(-45.0))
    assert arm.max_velocity[1] == pytest.approx(math.radians(60.0))
    assert arm.max_acceleration[1] == pytest.approx(math.radians(240.0))  # default 4 × max_velocity
    assert arm.joints[1].theta_offset == pytest.approx(math.radians(10.0))
    assert arm.joints[1].servo.direction == -1 and arm.joints[1].servo.zero_tick == 2048
    assert arm.tool[:3, 3] == pytest.approx([0.05, 0, 0])
    assert arm.tool[:3, :3] == pytest.approx(armctl.rpy_to_matrix([0, math.pi / 2, 0]))
    assert arm.bus.baudrate == 1_000_000 and arm.bus.port is None


def _edit(old: str, new: str, count: int = 1) -> str:
    assert old in VALID, old
    return VALID.replace(old, new, count)


# (case id, file text, the key path the message must name, a word the message must contain)
MALFORMED = [
    ("toml_syntax", VALID.replace('name = "j2"', 'name = "j2'), None, "line"),
    ("missing_name", _edit('name = "test_arm"\n', ""), "name", "missing"),
    ("missing_dh", _edit('dh = "standard"\n', ""), "dh", "missing"),
    ("unknown_dh", _edit('dh = "standard"', 'dh = "craig"'), "dh", "standard"),
    ("unknown_top_key", 'colour = "red"\n' + VALID, "colour", "unknown"),
    ("no_joints", VALID.split("[[joints]]")[0], "joints", "missing"),
    ("joints_not_tables", 'name = "x"\ndh = "standard"\njoints = [1, 2]\n', "joints[0]", "table"),
    ("missing_joint_key", _edit("a = 0.2\n", ""), "joints[1].a", "missing"),
    ("unknown_joint_key", _edit("a = 0.2\n", "a = 0.2\nlenght = 3\n"), "joints[1].lenght", "unknown"),
    ("string_for_number", _edit("d = 0.1", 'd = "0.1"'), "joints[0].d", "number"),
    ("bool_for_number", _edit("d = 0.1", "d = true"), "joints[0].d", "number"),
    ("nan", _edit("alpha = 0.0", "alpha = nan"), "joints[1].alpha", "finite"),
    ("inf", _edit("upper = 45.0", "upper = inf"), "joints[1].upper", "finite"),
    ("lower_ge_upper", _edit("lower = -45.0", "lower = 45.0"), "joints[1].upper", "greater"),
    ("zero_velocity", _edit("max_velocity = 60.0", "max_velocity = 0.0"), "joints[1].max_velocity", "positive"),
    ("negative_velocity", _edit("max_velocity = 90.0", "max_velocity = -5"), "joints[0].max_velocity", "positive"),
    ("home_outside", _edit("max_velocity = 60.0", "max_velocity = 60.0\nhome = 50.0"), "joints[1].home", "outside"),
    ("duplicate_joint_name", _edit('name = "j2"', 'name = "j1"'), "joints[1].name", "duplicate"),
    ("duplicate_servo_id", _edit("id = 2", "id = 1"), "joints[1].servo.id", "duplicate"),
    (
        "secondary_id_clash",
        _edit("direction = -1", "direction = -1\nsecondary_id = 1"),
        "joints[1].servo.secondary_id",
        "duplicate",
    ),
    ("unknown_servo_model", _edit('model = "XM430-W350"', 'model = "XM999"'), "joints[0].servo.model", "known"),
    ("bad_direction", _edit("direction = -1", "direction = 0"), "joints[1].servo.direction", "1"),
    ("servo_id_range", _edit("id = 2", "id = 300"), "joints[1].servo.id", "252"),
    ("float_servo_id", _edit("id = 2", "id = 2.0"), "joints[1].servo.id", "integer"),
    ("tool_xyz_len", _edit("xyz = [0.05, 0.0, 0.0]", "xyz = [0.05, 0.0]"), "tool.xyz", "3"),
    ("tool_rpy_type", _edit("rpy = [0.0, 90.0, 0.0]", 'rpy = [0.0, "90", 0.0]'), "tool.rpy[1]", "number"),
    ("unknown_tool_key", _edit("[tool]\n", "[tool]\nscale = 2\n"), "tool.scale", "unknown"),
    ("bad_protocol", VALID + "[bus]\nprotocol = 1.0\n", "bus.protocol", "2.0"),
    ("bad_baudrate", VALID + "[bus]\nbaudrate = 12\n", "bus.baudrate", "must be in"),
    (
        "unknown_operating_mode",
        _edit("direction = -1", 'direction = -1\noperating_mode = "wheel"'),
        "joints[1].servo.operating_mode",
        "position",
    ),
    ("gripper_open_eq_closed", VALID + "[gripper]\nopen = 10.0\nclosed = 10.0\n", "gripper.closed", "differ"),
    (
        "joint_is_array",
        _edit("[joints.servo]\nid = 1", "servo = [1]\n[joints.extra]\nid = 1"),
        "joints[0].servo",
        "table",
    ),
]


@pytest.mark.parametrize("text,key,word", [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED])
def test_malformed_config_is_refused_naming_file_and_key(tmp_path: Path, text: str, key: str | None, word: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        armctl.load_arm(path)
    message = str(info.value)
    assert str(path) in message
    if key is not None:
        assert f": {key}:" in message, message
    assert word.lower() in message.lower(), message
    assert "\n" not in message


def test_at_least_twenty_malformed_cases() -> None:
    assert len(MALFORMED) >= 20


def test_missing_file_and_non_utf8(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        armctl.load_arm(tmp_path / "absent.toml")
    junk = tmp_path / "junk.toml"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    with pytest.raises(ConfigError, match="junk.toml"):
        armctl.load_arm(junk)


# --------------------------------------------------------------------------------- names and plausible bounds

BAD_NAMES = [
    "/any/dir/x",
    "../../pwned",
    'j"/><bad x="',
    "a<b",
    "a&b",
    "nul\x00byte",
    "shoul,der",
    "pla\nnar",
    "planar ",
    " planar",
    "",
    "1st",
    "a" * 65,
    "ärm ☃",
    "tab\tname",
    "bidi\u202eeman",
    "e\u0301",  # NFD: e + combining acute
]


@pytest.mark.parametrize("where", ["arm", "joint", "gripper"])
@pytest.mark.parametrize("name", BAD_NAMES, ids=[repr(n)[:20] for n in BAD_NAMES])
def test_names_that_are_not_identifiers_are_refused(tmp_path: Path, where: str, name: str) -> None:
    toml_name = name.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    toml_name = toml_name.replace("\x00", "\\u0000")
    text = {
        "arm": _edit('name = "test_arm"', f'name = "{toml_name}"'),
        "joint": _edit('name = "j2"', f'name = "{toml_name}"'),
        "gripper": VALID + f'[gripper]\nname = "{toml_name}"\nopen = 10.0\nclosed = -10.0\n',
    }[where]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    key = {"arm": "name", "joint": "joints[1].name", "gripper": "gripper.name"}[where]
    with pytest.raises(ConfigError, match=rf": {re.escape(key)}: ") as info:
        armctl.load_arm(path)
    assert "\n" not in str(info.value) and len(str(info.value)) < len(str(path)) + 200


@pytest.mark.parametrize("name", ["wx250s", "_private", "joint.1", "a-b", "schulter_ß", "机械臂", "ärm", "A" * 64])
def test_identifier_names_load_including_unicode_letters(tmp_path: Path, name: str) -> None:
    path = tmp_path / "ok.toml"
    path.write_text(_edit('name = "j2"', f'name = "{name}"'))
    assert armctl.load_arm(path).joints[1].name == name


# (case id, edit, key, word): every number finite and inside its stated plausible range
ABSURD = [
    ("a_1e200", ("a = 0.2", "a = 1e200"), "joints[1].a", "[-10, 10] m"),
    ("d_1e308", ("d = 0.1", "d = 1e308"), "joints[0].d", "[-10, 10] m"),
    ("a_huge_int", ("a = 0.2", "a = 9223372036854775807"), "joints[1].a", "too large"),
    ("tool_xyz_1e308", ("xyz = [0.05, 0.0, 0.0]", "xyz = [0.05, 1e308, 0.0]"), "tool.xyz[1]", "[-10, 10] m"),
    ("limits_1e10", ("upper = 45.0", "upper = 1e10"), "joints[1].upper", "[-3600, 3600] deg"),
    ("alpha_1e6", ("alpha = 0.0", "alpha = 1e6"), "joints[1].alpha", "deg"),
    ("range_tiny", ("upper = 45.0", "upper = -44.999999999999"), "joints[1].upper", "below 0.01 deg"),
    ("maxvel_1e-300", ("max_velocity = 60.0", "max_velocity = 1e-300"), "joints[1].max_velocity", "[0.001, 100000]"),
    ("maxvel_1e308", ("max_velocity = 60.0", "max_velocity = 1e308"), "joints[1].max_velocity", "deg/s"),
    (
        "maxacc_1e-300",
        ("max_velocity = 60.0", "max_velocity = 60.0\nmax_acceleration = 1e-300"),
        "joints[1].max_acceleration",
        "deg/s²",
    ),
    ("rpy_1e300", ("rpy = [0.0, 90.0, 0.0]", "rpy = [0.0, 1e300, 0.0]"), "tool.rpy[1]", "deg"),
]


@pytest.mark.parametrize("edit,key,word", [c[1:] for c in ABSURD], ids=[c[0] for c in ABSURD])
def test_physically_absurd_numbers_are_refused_naming_the_key(
    tmp_path: Path, edit: tuple[str, str], key: str, word: str
) -> None:
    path = tmp_path / "absurd.toml"
    path.write_text(_edit(*edit))
    with pytest.raises(ConfigError, match=rf": {re.escape(key)}: ") as info:
        armctl.load_arm(path)
    assert word in str(info.value) and len(str(info.value)) < len(str(path)) + 120, str(info.value)


@pytest.mark.parametrize(
    "gripper,key,word",
    [
        ("open = 1e300\nclosed = 0.0", "gripper.open", "deg"),
        ("open = 0.001\nclosed = 0.0", "gripper.closed", "below 0.01 deg"),
        ("open = 10.0\nclosed = 0.0\nmax_velocity = 1e308", "gripper.max_velocity", "deg/s"),
    ],
)
def test_absurd_gripper_numbers_are_refused(tmp_path: Path, gripper: str, key: str, word: str) -> None:
    path = tmp_path / "g.toml"
    path.write_text(VALID + f"[gripper]\n{gripper}\n")
    with pytest.raises(ConfigError, match=rf": {re.escape(key)}: .*{re.escape(word)}"):
        armctl.load_arm(path)


def test_the_bounds_admit_every_shipped_arm_with_room_to_spare() -> None:
    for path in CONFIGS:
        arm = armctl.load_arm(path)
        assert np.all(np.abs(np.r_[arm.dh_a, arm.dh_d, arm.tool[:3, 3]]) <= MAX_LENGTH / 10)
        assert np.all(np.degrees(arm.max_velocity) >= VELOCITY_RANGE[0] * 100)
        assert np.all(np.degrees(arm.max_velocity) <= VELOCITY_RANGE[1] / 100)
        assert np.all(np.degrees(arm.max_acceleration) <= ACCELERATION_RANGE[1] / 100)
        assert np.all(np.abs(np.degrees(np.r_[arm.lower, arm.upper])) <= MAX_ANGLE / 5)
        assert np.all(np.degrees(arm.upper - arm.lower) >= MIN_RANGE * 100)


def test_a_config_with_a_byte_order_mark_loads(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + VALID.encode())
    assert armctl.load_arm(path).name == "test_arm"


@pytest.mark.parametrize("special", ["fifo", "directory", "/dev/zero", "too_large"])
def test_special_or_huge_files_are_refused_before_reading(tmp_path: Path, special: str) -> None:
    path = tmp_path / "arm.toml"
    if special == "fifo":
        os.mkfifo(path)
    elif special == "directory":
        path.mkdir()
    elif special == "too_large":
        path.write_text(VALID + "#" * (1 << 20) + "\n")
    else:
        path = Path(special)
    with pytest.raises(ConfigError, match="not a regular file|too large"):
        armctl.load_arm(path)


def test_more_joints_than_an_arm_has_are_refused(tmp_path: Path) -> None:
    head, joint = VALID.split("[[joints]]")[0], "[[joints]]" + VALID.split("[[joints]]")[1].split("[tool]")[0]
    joints = "".join(joint.replace('name = "j1"', f'name = "j{i}"').replace("id = 1", f"id = {i}") for i in range(33))
    path = tmp_path / "many.toml"
    path.write_text(head + joints)
    with pytest.raises(ConfigError, match=r"many.toml: joints: 33 joints; at most 32"):
        armctl.load_arm(path)
