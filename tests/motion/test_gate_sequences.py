"""One gate per arm, checked from the backend: random sequences of tick / resync / torque off-on / move / replay /
stop across one and two controllers on one backend never send a command that is not finite, or outside the
position, velocity or acceleration limits on the backend's own clock; and every way around the gate that the
reliability review found (finding #2) is refused, one test each."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.errors import BackendError, ParameterError, PlanningError, TrajectoryError
from armctl.model.workspace import Workspace
from armctl.motion.controller import Controller
from armctl.motion.gate import MAX_PERIOD, GatedCommand, SafetyGate
from armctl.motion.trajectory import Trajectory
from tests.helpers import load
from tests.motion.stub_backend import StubBackend

DT = 0.01


def _assert_within_limits_on_the_backend_clock(backend: StubBackend) -> None:
    """Every command the backend sent: finite, inside the limits; and while torque was on, each step within
    max velocity × elapsed time and each change of velocity within max acceleration × elapsed time (the arm is
    at rest when torque comes on)."""
    arm = backend.arm
    assert backend.sent, "the sequence sent nothing"
    # the reference each command moves from: the last command sent, or the pose held since torque came on (a
    # command at the moment torque comes on has a tick to get there)
    previous: tuple[float, np.ndarray] | None = (-DT, arm.home.copy())
    velocity = np.zeros(arm.n)
    torque_ons = list(backend.torque_on_at)
    g = arm.gripper
    last_grip: tuple[float, float] | None = None
    for t, q, grip, torque in backend.sent:
        assert np.all(np.isfinite(q))
        assert np.all(q >= arm.lower - 1e-9) and np.all(q <= arm.upper + 1e-9)
        if grip is not None:
            assert g is not None and g.lower - 1e-9 <= grip <= g.upper + 1e-9
            if last_grip is not None and t > last_grip[0]:
                assert abs(grip - last_grip[1]) <= g.max_velocity * (t - last_grip[0]) * (1 + 1e-9) + 1e-12
            last_grip = (t, grip)
        if not torque:
            previous = None  # stored, not acted on: torque on starts afresh from where the arm is
            continue
        ons = [(t_on, held) for t_on, held in torque_ons if (previous is None or previous[0] < t_on) and t_on <= t]
        if ons:
            t_on, held = ons[-1]
            previous, velocity = (min(t_on, t) - DT, held), np.zeros(arm.n)
        assert previous is not None
        elapsed = t - previous[0]
        assert elapsed >= DT - 1e-12, "the backend's clock advanced by a tick between commands"
        v = (q - previous[1]) / elapsed
        assert np.all(np.abs(v) <= arm.max_velocity * (1 + 1e-9) + 1e-12), np.degrees(v)
        assert np.all(np.abs(v - velocity) <= arm.max_acceleration * elapsed * (1 + 1e-6) + 1e-9), np.degrees(v)
        previous, velocity = (t, q), v


_ops = st.lists(
    st.one_of(
        st.tuples(st.just("tick"), st.integers(0, 1), st.integers(0, 2**31), st.integers(1, 6)),
        st.tuples(st.just("move"), st.integers(0, 1), st.integers(0, 2**31), st.just(0)),
        st.tuples(st.just("replay"), st.integers(0, 1), st.integers(0, 2**31), st.just(0)),
        st.tuples(st.just("resync"), st.integers(0, 1), st.just(0), st.just(0)),
        st.tuples(st.just("torque"), st.integers(0, 1), st.integers(0, 2**31), st.just(0)),
        st.tuples(st.just("raw_torque"), st.just(0), st.integers(0, 2**31), st.just(0)),
        st.tuples(st.just("stop"), st.integers(0, 1), st.just(0), st.just(0)),
        st.tuples(st.just("gripper"), st.integers(0, 1), st.integers(0, 2**31), st.just(0)),
    ),
    min_size=1,
    max_size=12,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=_ops, name=st.sampled_from(["open_manipulator_x", "wx250s"]), two=st.booleans())
def test_random_sequences_on_one_and_two_controllers_stay_within_the_limits(ops, name, two) -> None:
    arm = load(name)
    with StubBackend(arm) as backend:
        assert isinstance(backend, StubBackend)
        controllers = [Controller(backend, rate_hz=1 / DT)]
        controllers.append(Controller(backend, rate_hz=1 / DT) if two else controllers[0])
        assert controllers[1].gate is controllers[0].gate  # one gate per arm
        controllers[0].tick(arm.home)  # something is sent whatever the sequence
        for op, which, seed, repeat in ops:
            c, rng = controllers[which], np.random.default_rng(seed)
            if op == "tick":  # a wild stream, far outside the limits, straight at the gate
                for _ in range(repeat):
                    c.tick(rng.uniform(arm.lower - 1.0, arm.upper + 1.0))
            elif op == "move":
                try:
                    c.move_joints(arm.random_q(rng), speed=float(rng.uniform(0.3, 1.0)))
                except PlanningError:
                    pass
            elif op == "replay":
                t = np.arange(20) * 0.05
                q = np.clip(arm.random_q(rng) + 0.2 * np.sin(t)[:, None], arm.lower, arm.upper)
                try:
                    c.replay(Trajectory(t, q))
                except (TrajectoryError, PlanningError):
                    pass
            elif op == "resync":
                c.resync()
            elif op == "torque":
                c.set_torque(False)
                backend.sag(rng.uniform(-1.2, 1.2, arm.n))
                c.set_torque(True)
            elif op == "raw_torque":  # around the controllers: the backend still restarts its gate
                backend.set_torque(False)
                backend.sag(rng.uniform(-1.2, 1.2, arm.n))
                backend.set_torque(True)
            elif op == "stop":
                c.stop()
            elif op == "gripper" and arm.gripper is not None:
                g = arm.gripper
                target = float(rng.uniform(g.lower - 0.5, g.upper + 0.5))
                for _ in range(5):
                    c.tick(c.gate.last, gripper=target)
        _assert_within_limits_on_the_backend_clock(backend)


def test_two_controllers_ticking_alternately_share_the_gate_and_keep_the_limits() -> None:
    arm = load("wx250s")
    with StubBackend(arm) as backend:
        a, b = Controller(backend), Controller(backend)
        assert a.gate is b.gate
        far = np.clip(arm.home + 1.5, arm.lower, arm.upper)
        for _ in range(200):  # each drives towards its own goal, ticking in turn
            a.tick(far)
            b.tick(arm.lower)
        _assert_within_limits_on_the_backend_clock(backend)
        with pytest.raises(ParameterError, match="one gate per arm"):
            Controller(backend, rate_hz=50)  # another period: refused
        with pytest.raises(ParameterError, match="one gate per arm"):
            Controller(backend, margin=math.radians(5))  # another margin: refused


def test_resync_while_moving_brakes_within_the_limits_first() -> None:
    # without its table: the line to home + 1 rad on every joint goes through it (the gate would stop it there)
    arm = dataclasses.replace(load("wx250s"), workspace=Workspace())
    with StubBackend(arm) as backend:
        c = Controller(backend)
        goal = np.clip(arm.home + 1.0, arm.lower, arm.upper)
        for _ in range(40):
            c.tick(goal)
        assert c.gate.moving
        c.resync()
        assert not c.gate.moving
        with pytest.raises(RuntimeError, match="rest"):
            for _ in range(5):
                c.tick(goal)
            c.gate.reset(c.q)  # the gate itself refuses a restart mid-motion
        with pytest.raises(BackendError, match="rest first"):
            backend.resync_gate()
        _assert_within_limits_on_the_backend_clock(backend)


def test_torque_off_sag_and_on_resumes_from_where_the_arm_is() -> None:
    arm = load("wx250s")
    with StubBackend(arm) as backend:
        c = Controller(backend)
        hold = c.q
        c.tick(hold)
        backend.set_torque(False)  # not through the controller
        backend.sag(np.radians([0, -71, 0, 0, 0, 0]))
        sagged = backend.read_positions()
        backend.set_torque(True)
        command = c.tick(hold)  # the old pose: the gate starts from the sagged one
        assert np.abs(command.q - sagged).max() <= arm.max_acceleration.max() * DT * DT + 1e-12
        _assert_within_limits_on_the_backend_clock(backend)


# ------------------------------------------------------------------------------ forging routes (finding #2)


@pytest.fixture
def rig():
    arm = load("wx250s")
    with StubBackend(arm) as backend:
        yield arm, backend, backend.safety_gate(DT)


def test_no_module_token_and_the_constructor_refuses(rig) -> None:
    arm, _, _ = rig
    import armctl.motion.gate as gate_module

    assert not hasattr(gate_module, "_GATE_TOKEN")
    with pytest.raises(TypeError, match="SafetyGate"):
        GatedCommand(arm.home, 0.0, None, False, object())


def test_dataclasses_replace_is_refused(rig) -> None:
    arm, _, gate = rig
    with pytest.raises(TypeError):
        dataclasses.replace(gate(arm.home), q=arm.upper)  # type: ignore[type-var]


def test_subclassing_is_refused() -> None:
    with pytest.raises(TypeError, match="subclassed"):

        class Forged(GatedCommand):
            pass


def test_object_new_without_the_token_is_refused_at_the_backend(rig) -> None:
    arm, backend, gate = rig
    forged = object.__new__(GatedCommand)
    for name, value in (("_q", arm.upper), ("_t", 0.0), ("_gripper", None), ("_limited", False), ("_seq", 99)):
        object.__setattr__(forged, name, value)
    object.__setattr__(forged, "_gate", gate)
    object.__setattr__(forged, "_seal", object())
    with pytest.raises(BackendError, match="not a command from a SafetyGate"):
        backend.command_positions(forged)
    assert backend.sent == []


def test_writing_into_q_after_gating_is_refused(rig) -> None:
    arm, backend, gate = rig
    command = gate(arm.home)
    with pytest.raises(ValueError):
        command.q[:] = arm.upper
    with pytest.raises(ValueError):
        command.q.setflags(write=True)
    base = command.q.base
    base.setflags(write=True)  # the copy's owner can be unlocked...
    base[:] = arm.upper
    with pytest.raises(BackendError, match="changed after it was gated"):  # ...but the gate kept its own record
        backend.command_positions(command)
    assert backend.sent == []


def test_object_setattr_on_a_real_command_is_refused(rig) -> None:
    arm, backend, gate = rig
    command = gate(arm.home)
    with pytest.raises(AttributeError):
        command._q = arm.upper  # type: ignore[misc]
    object.__setattr__(command, "_q", arm.upper.copy())
    with pytest.raises(BackendError, match="changed after it was gated"):
        backend.command_positions(command)


def test_copies_and_pickles_are_refused(rig) -> None:
    arm, _, gate = rig
    command = gate(arm.home)
    for route in (copy.copy, copy.deepcopy, pickle.dumps):
        with pytest.raises(TypeError, match="copied"):
            route(command)


def test_a_huge_period_is_refused_and_non_finite_settings_too() -> None:
    arm = load("wx250s")
    for dt in (1e6, MAX_PERIOD * 1.01, math.inf, math.nan, 0.0):
        with pytest.raises(ParameterError, match="dt"):
            SafetyGate(arm, dt)
    with pytest.raises(ParameterError, match="margin"):
        SafetyGate(arm, DT, margin=math.nan)
    with pytest.raises(ParameterError, match="max_step"):
        SafetyGate(arm, DT, max_step=math.nan)
    joints = list(arm.joints)
    joints[0] = dataclasses.replace(joints[0], max_velocity=math.inf)
    with pytest.raises(ParameterError, match=f"{joints[0].name}: max_velocity"):
        SafetyGate(dataclasses.replace(arm, joints=tuple(joints)), DT)


def test_a_gate_for_a_copy_of_the_arm_with_wider_limits_is_refused(rig) -> None:
    arm, backend, _ = rig
    wide = dataclasses.replace(
        arm, joints=tuple(dataclasses.replace(j, lower=j.lower - 1.0, upper=j.upper + 1.0) for j in arm.joints)
    )
    gate = SafetyGate(wide, DT)
    gate.reset(backend.read_positions())
    with pytest.raises(BackendError, match="another gate|safety_gate"):
        backend.command_positions(gate(wide.upper))


def test_stale_and_replayed_commands_are_refused(rig) -> None:
    arm, backend, gate = rig
    first = gate(arm.home)
    second = gate(arm.home)
    with pytest.raises(BackendError, match="stale or replayed"):
        backend.command_positions(first)  # a newer one exists
    backend.command_positions(second)
    with pytest.raises(BackendError, match="stale or replayed"):
        backend.command_positions(second)  # sent once only
    assert len(backend.sent) == 1


def test_a_tampered_gate_is_caught_by_the_backend_naming_the_joint(rig) -> None:
    """Defence in depth: with the gate's own state forged (private attributes), the backend's check on its own
    clock still refuses a step beyond max velocity × elapsed time, or a position outside the arm's limits."""
    arm, backend, gate = rig
    gate._q = gate._q + np.array([0.5, 0, 0, 0, 0, 0])  # the gate now believes the waist is 29° further
    with pytest.raises(BackendError, match=rf"{arm.joint_names[0]}: command steps"):
        backend.command_positions(gate(gate.last))
    gate.upper = arm.upper + 1.0
    gate._restart(arm.upper + 0.5)
    gate._q = arm.upper + 0.5  # beyond the limits, as an attacker might leave it
    with pytest.raises(BackendError, match="outside its limits"):
        backend.command_positions(gate(arm.upper + 0.5))
    assert backend.sent == []


def test_nan_never_reaches_the_backend(rig) -> None:
    arm, backend, gate = rig
    with pytest.raises(ValueError, match="finite"):
        gate(np.full(arm.n, np.nan))
    with pytest.raises(ValueError, match="finite"):
        gate(arm.home, gripper=math.nan)
    assert backend.sent == []


def test_commands_from_a_closed_connection_are_refused() -> None:
    arm = load("open_manipulator_x")
    backend = StubBackend(arm)
    backend.connect()
    command = backend.safety_gate(DT)(arm.home)
    backend.close()
    backend.connect()
    with pytest.raises(BackendError, match="safety_gate"):
        backend.command_positions(command)


def test_a_joint_outside_the_margin_is_brought_in_not_jumped() -> None:
    arm = load("open_manipulator_x")
    with StubBackend(arm) as backend:
        margin = math.radians(10)
        q = arm.home.copy()
        q[1] = arm.upper[1] - math.radians(2)  # inside the limits, outside the margin
        backend.set_torque(False)
        backend.sag(q - backend.read_positions())
        backend.set_torque(True)
        c = Controller(backend, margin=margin)
        for _ in range(300):
            c.tick(arm.home)
        _assert_within_limits_on_the_backend_clock(backend)
        assert c.q[1] <= arm.upper[1] - margin + 1e-9
