"""The trajectory value: sampling, and timing against the arm's speed and acceleration limits (check, re-time)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from armctl import TrajectoryError
from armctl.motion.trajectory import RETIME_HINT, Trajectory, check_limits, limit_usage, retime, retime_factor
from tests.helpers import load

ARM = load("wx250s")


def test_retime_slows_just_enough() -> None:
    t = np.arange(101) * 0.01
    q = np.zeros((101, ARM.n))
    q[:, 0] = 1.5 * np.sin(2 * math.pi * t)  # peak 9.4 rad/s on the waist: too fast
    fast = Trajectory(t, q)
    factor = retime_factor(ARM, fast)
    assert factor > 1
    slow = retime(ARM, fast)
    assert retime_factor(ARM, slow) <= 1.0
    assert fast.duration * factor <= slow.duration <= fast.duration * factor * 1.1
    check_limits(ARM, slow)
    with pytest.raises(TrajectoryError, match="too fast"):
        check_limits(ARM, slow, speed=2.0)


def test_sample_interpolates_and_holds_the_ends() -> None:
    traj = Trajectory(np.array([0.0, 1.0]), np.array([[0.0] * ARM.n, [1.0] * ARM.n]))
    assert traj.sample(0.25)[0] == pytest.approx([0.25] * ARM.n)
    assert traj.sample(-1)[0] == pytest.approx([0.0] * ARM.n) and traj.sample(5)[0] == pytest.approx([1.0] * ARM.n)


def test_a_trajectory_too_fast_for_the_limits_is_refused_with_advice_and_no_flag() -> None:
    t = np.arange(20) * 0.01
    q = np.zeros((20, ARM.n))
    q[:, -1] = 0.5 * (np.arange(20) % 2)  # the wrist flips 0.5 rad every 10 ms
    fast = Trajectory(t, q)
    with pytest.raises(TrajectoryError, match=r"^fast.csv: too fast: wrist_rotate .*needs to play .*× slower") as info:
        check_limits(ARM, fast, source="fast.csv")
    assert info.value.hint == RETIME_HINT and "--" not in str(info.value)


def test_limit_usage_is_the_time_scale_that_just_touches_a_limit() -> None:
    t = np.arange(101) * 0.01
    q = np.zeros((101, ARM.n))
    q[:, 0] = 0.5 * ARM.max_velocity[0] * t  # constant speed at half the waist's limit
    usage = limit_usage(ARM, Trajectory(t, q))
    assert usage == pytest.approx(0.5)
    assert retime_factor(ARM, Trajectory(t, q)) == 1.0
    assert limit_usage(ARM, Trajectory(t, np.zeros((101, ARM.n)))) == 0.0


def test_a_slide_too_fast_for_its_limit_is_named_in_mm_per_second() -> None:
    rail = load("linear_rail")  # 40 mm/s, 200 mm/s²
    t = np.arange(101) * 0.01
    ramp = Trajectory(t, (0.3 + 0.08 * t)[:, None])  # 80 mm/s, steady: twice the limit, no acceleration
    with pytest.raises(TrajectoryError) as info:
        check_limits(rail, ramp, source="rail.csv")
    assert re.match(r"^rail\.csv: too fast: carriage moves at 80\.0 mm/s \(limit 40\.0\) at t = ", str(info.value))


def test_a_slide_accelerating_too_hard_is_named_in_mm_per_second_squared() -> None:
    rail = load("linear_rail")
    t = np.arange(201) * 0.005
    w = 2 * math.pi * 5.0  # 1 mm at 5 Hz: 31 mm/s at most (within 40), 987 mm/s² at most (5× the 200 allowed)
    shake = Trajectory(t, (0.5 + 0.001 * np.sin(w * t))[:, None])
    with pytest.raises(TrajectoryError) as info:
        check_limits(rail, shake)
    found = re.search(r"carriage accelerates at (\d+) mm/s² \(limit 200\)", str(info.value))
    assert found is not None, str(info.value)
    shown = float(found.group(1))
    assert shown == pytest.approx(np.abs(shake.accelerations()).max() * 1000.0, abs=0.5)  # the estimate, in mm/s²
    assert 0.7 * 0.001 * w**2 * 1000 < shown <= 0.001 * w**2 * 1000 + 1  # by hand: A·ω² = 987 mm/s², smoothed


@pytest.mark.parametrize("rate_hz", [100.0, 120.0])  # 120 Hz: stamps rounded to the file's 1 us
def test_a_time_optimal_plan_written_to_a_file_replays_as_it_is(tmp_path, rate_hz: float) -> None:
    """A plan at its limits (time-optimal) touches them to the last bit: read back it is not "too fast" by a
    rounding (limit usage 1 + 2e-14, or 1 + 1e-5 from 1 us stamps), and conditioning leaves it as it is; 0.1 %
    faster is still too fast."""
    from armctl.motion.conditioning import condition
    from armctl.motion.planning import joint_move
    from armctl.motion.trajectory_file import read_trajectory, write_trajectory

    q0, q1 = np.radians([-23.1, -3.8, 35.9, -0.5, -1.2, 0.0]), np.radians([-0.1, -63.1, 50.5, 1.3, 2.5, 0.0])
    plan = joint_move(ARM, q0, q1, dt=1.0 / rate_hz)
    path = write_trajectory(tmp_path / "plan.csv", ARM, plan, rate_hz=rate_hz)
    read = read_trajectory(path, ARM)
    check_limits(ARM, read, source="plan.csv")
    conditioned = condition(ARM, read, source="plan.csv")
    assert not conditioned.changed, conditioned.summary()
    np.testing.assert_array_equal(conditioned.trajectory.q, read.q)
    with pytest.raises(TrajectoryError, match="too fast"):
        check_limits(ARM, read.scaled(1 / 1.001))
