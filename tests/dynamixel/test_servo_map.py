"""armctl.dynamixel.servo_map: rad ↔ ticks arithmetic, the servo map of the shipped arms, ranges and refusals."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import armctl
from armctl.dynamixel.servo_map import Channel, Role, ServoMap, rad_to_tick, tick_to_rad
from armctl.errors import ConfigError
from armctl.model.arm import OperatingMode
from armctl.model.servos import SERVO_MODELS
from tests.helpers import config, load

XM = SERVO_MODELS["XM430-W350"]
TPR = XM.ticks_per_rev


def test_worked_example_from_the_docstring():
    assert rad_to_tick(math.pi / 2, 2048, 1, TPR) == 3072
    assert rad_to_tick(math.pi / 2, 2048, -1, TPR) == 1024  # mirrored secondary
    assert rad_to_tick(0.0, 1234, -1, TPR) == 1234
    assert tick_to_rad(3072, 2048, 1, TPR) == pytest.approx(math.pi / 2)
    assert tick_to_rad(1024, 2048, -1, TPR) == pytest.approx(math.pi / 2)
    # one tick is 2π/4096 rad
    assert tick_to_rad(2049, 2048, 1, TPR) == pytest.approx(2 * math.pi / 4096)


@settings(max_examples=300, deadline=None)
@given(tick=st.integers(-1_048_575, 1_048_575), zero=st.integers(-4096, 8192), sign=st.sampled_from([1, -1]))
def test_whole_ticks_round_trip_exactly(tick, zero, sign):
    assert rad_to_tick(tick_to_rad(tick, zero, sign, TPR), zero, sign, TPR) == tick


@settings(max_examples=300, deadline=None)
@given(q=st.floats(-20.0, 20.0), zero=st.integers(0, 4095), sign=st.sampled_from([1, -1]))
def test_angles_round_trip_within_half_a_tick(q, zero, sign):
    back = tick_to_rad(rad_to_tick(q, zero, sign, TPR), zero, sign, TPR)
    assert abs(back - q) <= 0.5 * 2 * math.pi / TPR + 1e-12


def test_conversion_is_monotonic_and_vectorised():
    q = np.linspace(-math.pi, math.pi, 1001)
    up, down = rad_to_tick(q, 2048, 1, TPR), rad_to_tick(q, 2048, -1, TPR)
    assert up.shape == q.shape and up.dtype == np.int64
    assert np.all(np.diff(up) >= 0) and np.all(np.diff(down) <= 0)
    np.testing.assert_array_equal(up - 2048, -(down - 2048))


def test_wx250s_servo_map_roles_signs_and_order():
    arm = load("wx250s")
    smap = ServoMap.from_arm(arm)
    assert smap.ids == (1, 2, 3, 4, 5, 6, 7, 8, 9)
    roles = {c.servo_id: c.role for c in smap.channels}
    assert roles[3] is Role.SECONDARY and roles[5] is Role.SECONDARY and roles[9] is Role.GRIPPER
    # Interbotix's factory shadows have the opposite Drive Mode of their primaries: they count the same way
    assert smap.channel(2).sign == 1 and smap.channel(3).sign == 1
    assert smap.channel(3).name == "shoulder" and smap.channel(3).index == 1
    assert smap.channel(9).index == arm.n and smap.gripper is smap.channel(9)
    assert smap.channel(3).label == "servo 3 (shoulder, secondary)" and smap.channel(1).label == "servo 1 (waist)"
    assert 4 in smap and 42 not in smap and len(smap) == 9


def test_goal_ticks_follow_direction_zero_and_mirror():
    arm = load("wx250s")
    joints = list(arm.joints)
    joints[1] = dataclasses.replace(joints[1], servo=dataclasses.replace(joints[1].servo, secondary_direction=-1))
    joints[2] = dataclasses.replace(joints[2], servo=dataclasses.replace(joints[2].servo, zero_tick=2020, direction=-1))
    arm = dataclasses.replace(arm, joints=tuple(joints))
    smap = ServoMap.from_arm(arm)
    q = np.radians([10.0, 20.0, -30.0, 40.0, -50.0, 60.0])
    ids, ticks = smap.goal_ticks(q, gripper=math.radians(5.0))
    goal = dict(zip(ids, ticks.tolist()))
    per_rad = TPR / (2 * math.pi)
    assert goal[1] == round(2048 + q[0] * per_rad)
    assert goal[2] == round(2048 + q[1] * per_rad) and goal[3] == round(2048 - q[1] * per_rad)  # mirrored
    # direction -1, the secondary still +1 as configured
    assert goal[4] == round(2020 - q[2] * per_rad) and goal[5] == round(2048 + q[2] * per_rad)
    assert goal[9] == round(2048 + math.radians(5.0) * per_rad)
    ids_no_gripper, _ = smap.goal_ticks(q)
    assert 9 not in ids_no_gripper and len(ids_no_gripper) == 8
    # and back: the primaries give q, the gripper its angle
    back, grip = smap.positions([goal[i] for i in smap.ids])
    np.testing.assert_allclose(back, q, atol=0.5 / per_rad)
    assert grip == pytest.approx(math.radians(5.0), abs=0.5 / per_rad)


def test_positions_use_primaries_and_validate_shape():
    smap = ServoMap.from_arm(load("wx250s"))
    ticks = np.full(len(smap), 2048)
    ticks[smap.ids.index(3)] = 0  # a secondary disagreeing does not change q
    q, grip = smap.positions(ticks)
    np.testing.assert_array_equal(q, np.zeros(6))
    assert grip == 0.0
    with pytest.raises(ValueError):
        smap.positions(ticks[:-1])
    with pytest.raises(ValueError):
        smap.goal_ticks(np.zeros(5))


def test_tick_range_clips_a_half_turn_limit_by_one_tick():
    arm = load("wx250s")
    smap = ServoMap.from_arm(arm)
    waist = smap.channel(1)
    assert waist.unclipped_range == (0, 4096) and waist.tick_range == (0, 4095)
    shoulder = smap.channel(2)
    assert shoulder.tick_range == (round(2048 - 108 / 360 * 4096), round(2048 + 114 / 360 * 4096))
    # the shadow counts as its primary: Interbotix's own limits for both, 819 ~ 3345 (wx250s.yaml)
    assert smap.channel(3).tick_range == shoulder.tick_range == (819, 3345)
    assert smap.range_problems() == []
    ids, ticks = smap.goal_ticks(np.array([arm.upper[0], 0, 0, 0, 0, 0]))  # the limit: clipped by one tick
    assert ticks[0] == 4095


def test_range_problems_and_extended_mode():
    arm = load("wx250s")
    servo = dataclasses.replace(arm.joints[0].servo, zero_tick=2500)  # ±180° from 2500 runs past 4095
    arm_off = dataclasses.replace(arm, joints=(dataclasses.replace(arm.joints[0], servo=servo),) + arm.joints[1:])
    problems = ServoMap.from_arm(arm_off).range_problems()
    assert len(problems) == 1 and "servo 1 (waist)" in problems[0] and "0 ~ 4095" in problems[0]
    extended = dataclasses.replace(servo, operating_mode=OperatingMode.EXTENDED_POSITION)
    arm_ext = dataclasses.replace(arm, joints=(dataclasses.replace(arm.joints[0], servo=extended),) + arm.joints[1:])
    smap = ServoMap.from_arm(arm_ext)
    assert smap.range_problems() == [] and smap.channel(1).tick_range == (452, 4548)


def test_goal_ticks_refuse_positions_beyond_the_limits():
    arm = load("open_manipulator_x")
    smap = ServoMap.from_arm(arm)
    q = arm.home.copy()
    q[1] = arm.upper[1] + math.radians(5.0)
    with pytest.raises(ValueError, match=r"servo 12 \(joint2\)"):
        smap.goal_ticks(q)
    with pytest.raises(ValueError, match="gripper"):
        smap.goal_ticks(arm.home, gripper=arm.gripper.upper + 0.5)


def test_zero_tick_overrides_and_missing_servos():
    arm = load("wx250s")
    smap = ServoMap.from_arm(arm, {2: 2100, 3: 1990, 9: 1500})
    assert smap.channel(2).zero_tick == 2100 and smap.channel(3).zero_tick == 1990
    assert smap.channel(9).zero_tick == 1500 and smap.channel(1).zero_tick == 2048
    with pytest.raises(ValueError, match="has no"):
        ServoMap.from_arm(load("planar_2link"))
    with pytest.raises(ValueError, match="duplicate"):
        c = Channel(1, "a", Role.PRIMARY, 0, XM, 2048, 1, -1.0, 1.0)
        ServoMap((c, c), 1)


def _wx250s_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = Path(config("wx250s")).read_text()
    assert old in text, old
    path = tmp_path / "wx250s.toml"
    path.write_text(text.replace(old, new))
    return path


def test_a_secondary_counts_against_its_primary_unless_the_config_says_otherwise(tmp_path: Path) -> None:
    line = "secondary_direction = 1        # Drive_Mode 1 vs the primary's 0 [Y]: mirrored, it counts ticks as the primary does\n"
    arm = armctl.load_arm(_wx250s_variant(tmp_path, line, ""))  # both shadows without the key
    smap = ServoMap.from_arm(arm)
    assert arm.joints[1].servo.secondary_direction == -1  # the default: -direction
    assert [smap.channel(i).sign for i in (2, 3, 4, 5)] == [1, -1, 1, -1]
    ids, ticks = smap.goal_ticks(np.radians([0.0, 90.0, 0.0, 0.0, 0.0, 0.0]))
    goal = dict(zip(ids, ticks.tolist()))
    assert (goal[2], goal[3]) == (3072, 1024)  # the module docstring's example


@pytest.mark.parametrize(
    "old, new, words",
    [
        ("secondary_direction = 1 ", "secondary_direction = 0 ", ("secondary_direction", "1 or -1")),
        ("secondary_direction = 1 ", "secondary_direction = 2 ", ("secondary_direction",)),
        (
            "secondary_id = 3               # shoulder_shadow: Secondary_ID = 2, Drive_Mode 1 (mirrored) [Y]\n"
            "secondary_zero_tick = 2048\n",
            "",
            ("secondary_direction", "without secondary_id"),
        ),
    ],
)
def test_a_bad_secondary_direction_is_a_config_error(
    tmp_path: Path, old: str, new: str, words: tuple[str, ...]
) -> None:
    path = _wx250s_variant(tmp_path, old, new)
    with pytest.raises(ConfigError) as caught:
        armctl.load_arm(path)
    for word in words:
        assert word in str(caught.value)
