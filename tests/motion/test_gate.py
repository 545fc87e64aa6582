"""The safety gate: whatever is asked, what it sends stays within position, velocity, acceleration and step
limits; a command that did not pass through it cannot be made."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import EXIT_USAGE, ParameterError
from armctl.model.workspace import Workspace
from armctl.motion.gate import GatedCommand, SafetyGate, check_margin
from tests.helpers import CONFIG_IDS, load

TOL = 1e-9


@pytest.mark.parametrize("name", CONFIG_IDS)
@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dt=st.sampled_from([0.002, 0.01, 0.02]),
    scale=st.floats(0.05, 1.0),
    margin_deg=st.floats(0.0, 5.0),
)
def test_gate_output_respects_every_limit(name: str, seed: int, dt: float, scale: float, margin_deg: float) -> None:
    arm = load(name)
    rng = np.random.default_rng(seed)
    margin = np.radians(margin_deg)
    gate = SafetyGate(arm, dt, margin=margin, velocity_scale=scale)
    inset = margin * arm.per_radian  # a prismatic joint keeps 1 mm per degree of margin
    q = np.clip(arm.random_q(rng), arm.lower + inset, arm.upper - inset)
    gate.reset(q)
    sent = [q]
    for tick in range(200):
        if tick % int(rng.integers(1, 40)) == 0:  # jumpy, often out-of-limit, sometimes absurd requests
            desired = rng.uniform(arm.lower - 2.0, arm.upper + 2.0)
        command = gate(desired)
        assert isinstance(command, GatedCommand) and not command.q.flags.writeable
        sent.append(command.q)
    Q = np.array(sent)
    v = np.diff(Q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    assert np.all(arm.lower + inset - TOL <= Q) and np.all(arm.upper - inset + TOL >= Q)
    assert np.all(np.abs(v) <= arm.max_velocity * scale * (1 + 1e-9) + TOL)
    assert np.all(np.abs(a) <= arm.max_acceleration * (1 + 1e-6) + 1e-6)
    assert np.all(np.abs(np.diff(Q, axis=0)) <= gate.max_step + TOL)


def test_gate_reaches_a_reachable_target_exactly_and_reports_limiting() -> None:
    arm = load("wx250s")
    gate = SafetyGate(arm, 0.01)
    gate.reset(arm.home)
    target = arm.home + np.radians(20.0)
    first = gate(target)
    assert first.limited  # a 20° jump is not one tick's motion
    for _ in range(500):
        last = gate(target)
    assert np.array_equal(last.q, target) and not last.limited
    assert last.t == pytest.approx(501 * 0.01)


def test_gate_clamps_beyond_limits_with_margin() -> None:
    # every joint at its upper limit folds the OM-X into itself: without its workspace, the joint limits alone
    arm = dataclasses.replace(load("open_manipulator_x"), workspace=Workspace())
    margin = np.radians(2.0)
    gate = SafetyGate(arm, 0.01, margin=margin)
    gate.reset(arm.home)
    for _ in range(2000):
        command = gate(arm.upper + 1.0)
    assert command.q == pytest.approx(arm.upper - margin) and command.limited


def test_a_margin_that_leaves_a_joint_no_range_is_a_parameter_error_naming_the_joint() -> None:
    arm = load("open_manipulator_x")
    span = arm.upper - arm.lower
    narrowest = arm.joint_names[int(np.argmin(span))]
    assert check_margin(arm, 0.4 * span.min()) == 0.4 * span.min()
    for margin in (-0.01, 0.5 * span.min(), float("nan")):
        with pytest.raises(ParameterError, match=rf"^margin .* deg must be .*\({narrowest}, the narrowest") as info:
            SafetyGate(arm, 0.01, margin=margin)
        assert isinstance(info.value, ValueError) and info.value.exit_code == EXIT_USAGE
    with pytest.raises(ParameterError, match="dt must be positive"):
        SafetyGate(arm, 0.0)
    with pytest.raises(ParameterError, match="velocity_scale"):
        SafetyGate(arm, 0.01, velocity_scale=1.5)


def test_commands_cannot_be_forged_and_gate_needs_a_start() -> None:
    arm = load("wx250s")
    with pytest.raises(TypeError, match="SafetyGate"):
        GatedCommand(np.zeros(arm.n), 0.0)
    gate = SafetyGate(arm, 0.01)
    with pytest.raises(RuntimeError, match="reset"):
        gate(arm.home)
    gate.reset(arm.home)
    with pytest.raises(ValueError, match="finite"):
        gate(np.full(arm.n, np.nan))
    with pytest.raises(ValueError, match="shape"):
        gate(np.zeros(arm.n + 1))


def test_gripper_is_gated_too() -> None:
    arm = load("wx250s")
    gate = SafetyGate(arm, 0.01)
    gate.reset(arm.home, gripper=arm.gripper.closed)
    command = gate(arm.home, gripper=arm.gripper.upper + 1.0)
    assert command.gripper == pytest.approx(arm.gripper.closed + arm.gripper.max_velocity * 0.01)
    for _ in range(1000):
        command = gate(arm.home, gripper=arm.gripper.upper + 1.0)
    assert command.gripper == pytest.approx(arm.gripper.upper)


def test_a_plan_within_the_limits_passes_the_gate_unchanged() -> None:
    """Streaming a feasible quintic must not be throttled: the gate changes only what breaks a limit."""
    from armctl.model.workspace import Workspace
    from armctl.motion.planning import joint_move

    # random joint moves, not all of them above the table: the workspace is not what this test is about
    arm = dataclasses.replace(load("wx250s"), workspace=Workspace(self_collision=False))
    rng = np.random.default_rng(7)
    for _ in range(10):
        q0, q1 = arm.random_q(rng), arm.random_q(rng)
        plan = joint_move(arm, q0, q1, dt=0.01)
        gate = SafetyGate(arm, 0.01)
        gate.reset(q0)
        sent = np.array([gate(q).q for q in plan.q[1:]])
        assert sent == pytest.approx(plan.q[1:], abs=1e-12)
