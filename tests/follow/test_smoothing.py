"""The ruckig smoother: its velocity, acceleration and jerk bounds hold on the commands it samples, it reaches
a fixed target and stays there, and a step in the target never makes a step in the commands."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import ParameterError
from armctl.follow.smoothing import JERK_PER_ACCELERATION, LIMIT_SHARE, Limits, Smoother, arm_limits
from tests.helpers import load

DT = 0.01
TOL = 1e-6  # relative slack on sampled finite differences


def run(smoother: Smoother, targets: np.ndarray, ticks_each: int) -> np.ndarray:
    """Commands (N, n) for each target held ``ticks_each`` ticks, with the start prepended."""
    out = [smoother.q.copy()]
    for target in targets:
        for _ in range(ticks_each):
            out.append(smoother.step(target))
    return np.array(out)


def differences(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return v, a, np.diff(a, axis=0) / DT


def test_limits_come_from_the_arm() -> None:
    arm = load("vx300s")
    limits = arm_limits(arm)
    np.testing.assert_allclose(limits.velocity, LIMIT_SHARE * arm.max_velocity)
    np.testing.assert_allclose(limits.acceleration, LIMIT_SHARE * arm.max_acceleration)
    np.testing.assert_allclose(limits.jerk, JERK_PER_ACCELERATION * limits.acceleration)
    with pytest.raises(ParameterError):
        Limits([1.0], [0.0], [1.0])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.lists(st.floats(-2.5, 2.5), min_size=6, max_size=6), min_size=1, max_size=4))
def test_bounds_hold_on_random_step_targets(targets: list[list[float]]) -> None:
    arm = load("vx300s")
    limits = arm_limits(arm)
    q = run(Smoother(np.zeros(arm.n), DT, limits), np.array(targets), 40)
    v, a, j = differences(q)
    assert np.all(np.abs(v) <= limits.velocity * (1 + TOL) + 1e-9)
    # sampled differences of a continuous profile: the mean over a tick of a bounded derivative is bounded
    assert np.all(np.abs(a) <= limits.acceleration * (1 + TOL) + 1e-6)
    # the third difference spans three ticks of a piecewise-constant jerk: bounded by it too
    assert np.all(np.abs(j) <= limits.jerk * (1 + TOL) + 1e-3)


def test_converges_to_a_fixed_target_and_stays() -> None:
    arm = load("vx300s")
    target = np.radians([40.0, -30.0, 20.0, 90.0, -45.0, 120.0])
    s = Smoother(np.zeros(arm.n), DT, arm_limits(arm))
    q = run(s, target[None], 300)
    np.testing.assert_allclose(q[-1], target, atol=1e-9)
    np.testing.assert_allclose(s.v, 0.0, atol=1e-9)
    np.testing.assert_allclose(q[-50:], np.broadcast_to(target, (50, arm.n)), atol=1e-9)


def test_a_step_target_never_jumps_the_commands() -> None:
    arm = load("vx300s")
    limits = arm_limits(arm)
    s = Smoother(np.zeros(arm.n), DT, limits)
    q = run(s, np.array([np.full(arm.n, 1.5), np.full(arm.n, -1.5)]), 100)  # two 86° steps, one reversing
    steps = np.abs(np.diff(q, axis=0))
    assert np.all(steps <= limits.velocity * DT * (1 + TOL))
    # the very first command moves by at most what the jerk limit allows from rest in one tick
    assert np.all(steps[0] <= limits.jerk * DT**3 / 6 * (1 + TOL) + 1e-12)


def test_slower_limits_move_slower() -> None:
    arm = load("vx300s")
    limits = arm_limits(arm).scaled(0.25)
    q = run(Smoother(np.zeros(arm.n), DT, limits), np.full((1, arm.n), 1.0), 200)
    assert np.max(np.abs(np.diff(q, axis=0))) <= 0.25 * LIMIT_SHARE * arm.max_velocity.max() * DT * (1 + TOL)
