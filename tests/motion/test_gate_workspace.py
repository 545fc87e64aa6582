"""The gate keeps streamed commands inside the arm's workspace (the table, the keep-out around the base, boxes,
self-collision): a stream walking the tool into the floor stops above it within the acceleration limits, says
why once, and never sends a configuration that :func:`armctl.motion.collision.outside` (the numpy reference the
plans use) refuses; the compiled per-tick screen agrees with that reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import armctl
from armctl.model.workspace import KeepOutBox, Workspace
from armctl.motion.collision import capsules, link_radius, outside, outside_now
from armctl.motion.controller import Controller
from armctl.motion.gate import SafetyGate
from tests.helpers import ROOT, load
from tests.motion.stub_backend import StubBackend

DT = 0.01


def lowest_point(arm, q: np.ndarray) -> float:
    """The lowest point (m) of the capsules of every body but the base column, at joints ``q``."""
    return min(float(p[:, 2].min()) for p in capsules(arm, q)[1:]) - link_radius(arm)


def stream_line(gate: SafetyGate, arm, q0: np.ndarray, velocity: np.ndarray, ticks: int) -> np.ndarray:
    """Stream IK of a tool point moving at ``velocity`` (3,) m/s from its pose at ``q0`` through ``gate``: the
    commands (ticks + 1, n), the start first."""
    goal = arm.fk(q0)
    start = goal[:3, 3].copy()
    q, sent = q0.copy(), [q0.copy()]
    for k in range(1, ticks + 1):
        goal[:3, 3] = start + velocity * k * gate.dt
        q = gate(arm.ik(goal, q0=q, max_searches=1).q).q.copy()
        sent.append(q)
    return np.array(sent)


def assert_within_motion_limits(arm, Q: np.ndarray, dt: float) -> None:
    v = np.diff(Q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    assert np.all(np.abs(v) <= arm.max_velocity * (1 + 1e-9) + 1e-9)
    assert np.all(np.abs(a) <= arm.max_acceleration * (1 + 1e-6) + 1e-6)


def test_a_stream_walking_the_tool_into_the_floor_stops_above_it_and_says_why_once() -> None:
    arm = load("wx250s")  # table_z = 0
    gate = SafetyGate(arm, DT)
    gate.reset(arm.home)
    Q = stream_line(gate, arm, arm.home, np.array([0.0, 0.0, -0.2]), 400)  # 0.36 m down to 0.44 m under the table
    assert not outside(arm, Q).any()
    lowest = [lowest_point(arm, q) for q in Q]
    assert min(lowest) >= -1e-9  # never into the table ...
    assert lowest[-1] < 0.005  # ... and held close above it, not short of it: 5 mm
    assert np.array_equal(Q[-1], Q[-2])  # at rest
    assert gate.workspace_stops == 1
    assert gate.workspace_stop is not None and "into the table" in gate.workspace_stop
    assert_within_motion_limits(arm, Q, DT)


def test_after_a_workspace_stop_the_stream_moves_away_and_the_stop_ends() -> None:
    arm = load("wx250s")
    gate = SafetyGate(arm, DT)
    gate.reset(arm.home)
    Q = stream_line(gate, arm, arm.home, np.array([0.0, 0.0, -0.2]), 300)
    up = stream_line(gate, arm, Q[-1], np.array([0.0, 0.0, 0.1]), 60)
    assert arm.fk(up[-1])[2, 3] > arm.fk(Q[-1])[2, 3] + 0.03  # it rises again: 30 mm of 60 at the commanded speed
    assert gate.workspace_stop is None and gate.workspace_stops == 1


def test_a_stream_that_starts_in_the_table_may_leave_it_and_then_stays_out() -> None:
    arm = load("wx250s")
    low = arm.home.copy()
    low[1], low[2] = np.radians(60.0), np.radians(10.0)  # shoulder forward, elbow up: the wrist in the table
    assert outside(arm, low[None])[0] and lowest_point(arm, low) < 0
    gate = SafetyGate(arm, DT)
    gate.reset(low)
    sent = [low]
    for _ in range(300):  # straight back to home, through the table surface, then into it again
        sent.append(gate(arm.home).q.copy())
    back = stream_line(gate, arm, sent[-1], np.array([0.0, 0.0, -0.3]), 300)
    Q = np.vstack([sent, back[1:]])
    bad = outside(arm, Q)
    first_clear = int(np.argmin(bad))
    assert first_clear > 0 and not bad[first_clear:].any()
    assert np.allclose(sent[-1], arm.home)
    assert gate.workspace_stops == 1


def test_the_compiled_screen_agrees_with_the_reference_on_random_configurations() -> None:
    rng = np.random.default_rng(7)
    for name in ("wx250s", "open_manipulator_x", "planar_2link"):
        arm = load(name)
        Q = arm.random_q(rng, 1500)
        reference = outside(arm, Q)
        assert 0.05 < reference.mean() < 0.95 or name == "planar_2link", reference.mean()
        assert np.array_equal(outside_now(arm, Q), reference), name
    # a keep-out box and self-collision on an arm without them by default
    arm = load("wx250s")
    box = KeepOutBox("camera", np.array([0.2, -0.3, 0.0]), np.array([0.3, -0.2, 0.4]))
    arm = dataclasses.replace(arm, workspace=Workspace(0.0, 0.07, 0.07, (box,), True))
    Q = arm.random_q(rng, 1500)
    assert np.array_equal(outside_now(arm, Q), outside(arm, Q))
    # prismatic joints slide their links (the x, y, θ arm over a keep-out box it can drive into)
    arm = armctl.load_arm(ROOT / "tests" / "data" / "planar_xy_theta.toml")
    lo, hi = arm.fk(arm.home)[:3, 3] + [0.05, -0.05, -0.05], arm.fk(arm.home)[:3, 3] + [0.15, 0.05, 0.05]
    arm = dataclasses.replace(arm, workspace=Workspace(boxes=(KeepOutBox("post", lo, hi),)))
    Q = arm.random_q(rng, 1500)
    reference = outside(arm, Q)
    assert 0.0 < reference.mean() < 1.0, reference.mean()
    assert np.array_equal(outside_now(arm, Q), reference)


@pytest.mark.parametrize("name", ["wx250s", "open_manipulator_x"])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_streams_never_send_a_configuration_outside_the_workspace(name: str, seed: int) -> None:
    arm = load(name)
    rng = np.random.default_rng(seed)
    gate = SafetyGate(arm, DT)
    gate.reset(arm.home)
    sent = [arm.home]
    desired = arm.home
    for tick in range(200):
        if tick % 25 == 0:  # jumpy targets anywhere in the limits, many of them through the table or the arm
            desired = arm.random_q(rng)
        sent.append(gate(desired).q.copy())
    Q = np.array(sent)
    assert not outside(arm, Q).any()
    assert_within_motion_limits(arm, Q, DT)


def test_the_controller_announces_a_workspace_stop_once() -> None:
    arm = load("wx250s")
    backend = StubBackend(arm)
    backend.connect()
    notices: list[str] = []
    controller = Controller(backend, rate_hz=1.0 / DT, on_notice=notices.append)
    goal = arm.fk(arm.home)
    for _ in range(300):
        goal[2, 3] -= 0.002
        controller.tick(arm.ik(goal, q0=controller.q, max_searches=1).q)
    assert len(notices) == 1 and "held at the edge of the workspace" in notices[0] and "table" in notices[0]
    assert not outside(arm, np.array([q for _, q, _, _ in backend.sent])).any()


def test_a_stop_while_the_gate_brakes_at_the_edge_ends_at_rest_there() -> None:
    arm = load("wx250s")
    backend = StubBackend(arm)
    backend.connect()
    controller = Controller(backend, rate_hz=1.0 / DT)
    goal = arm.fk(arm.home)
    for _ in range(400):
        goal[2, 3] -= 0.004
        controller.tick(arm.ik(goal, q0=controller.q, max_searches=1).q)
        if controller.gate.workspace_stop is not None and controller.gate.moving:
            break
    assert controller.gate.moving, "the stream never reached the table"
    before = len(backend.sent)
    controller.stop()
    # at rest within the braking time (a joint at 3 rad/s stops in 25 ticks), not after stop()'s 5 s budget
    assert not controller.gate.moving and len(backend.sent) - before <= 30
    assert not outside(arm, np.array([q for _, q, _, _ in backend.sent])).any()
