"""MujocoBackend: the backend contract, plus what only a simulation promises (lockstep clock, determinism,
start at home, hand-guiding, real-time pacing)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

import armctl
from armctl.errors import BackendError
from armctl.twin.backend import MujocoBackend, ServoLoop
from tests.backend_contract import CONTROL_DT, BackendContract
from tests.helpers import load


class TestMujocoContract(BackendContract):
    def make_backend(self, arm: armctl.Arm) -> MujocoBackend:
        return MujocoBackend(arm)


def test_starts_settled_at_home(arm: armctl.Arm) -> None:
    with MujocoBackend(arm) as backend:
        np.testing.assert_allclose(backend.read_positions(), arm.home, atol=1e-12)
        backend.wait(0.5)
        np.testing.assert_allclose(backend.read_positions(), arm.home, atol=math.radians(0.5))
        if arm.gripper is not None:
            assert backend.read_gripper() == pytest.approx(arm.gripper.open, abs=math.radians(0.5))
        else:
            assert backend.read_gripper() is None


def test_clock_is_lockstep_and_drift_free() -> None:
    with MujocoBackend(load("planar_2link"), timestep=0.002) as backend:
        assert backend.now() == 0.0
        for _ in range(300):
            backend.wait(0.003)  # not a whole number of steps: rounding must not accumulate
        assert backend.now() == pytest.approx(0.9, abs=0.002)
        backend.wait(0.0)
        assert backend.now() == pytest.approx(0.9, abs=0.002)


def _run(arm: armctl.Arm) -> np.ndarray:
    rng = np.random.default_rng(7)
    with MujocoBackend(arm) as backend:
        gate = backend.safety_gate(CONTROL_DT)
        goal = arm.random_q(rng)
        for _ in range(100):
            backend.command_positions(gate(goal))
            backend.wait(CONTROL_DT)
        return backend.read_positions()


def test_deterministic() -> None:
    arm = load("wx250s")
    np.testing.assert_array_equal(_run(arm), _run(arm))


def test_reconnect_starts_afresh() -> None:
    arm = load("open_manipulator_x")
    backend = MujocoBackend(arm)
    backend.connect()
    backend.place(arm.home + 0.3)
    backend.wait(0.1)
    backend.close()
    backend.connect()
    assert backend.now() == 0.0
    np.testing.assert_allclose(backend.read_positions(), arm.home, atol=1e-12)
    backend.close()


def test_torque_off_ignores_commands_until_torque_on() -> None:
    arm = load("planar_2link")  # horizontal: gravity does not move it, so only the servos could
    with MujocoBackend(arm, torque=False) as backend:
        assert not backend.torque
        gate = backend.safety_gate(CONTROL_DT)
        for _ in range(100):
            backend.command_positions(gate(np.array([1.0, -1.0])))
            backend.wait(CONTROL_DT)
        np.testing.assert_allclose(backend.read_positions(), arm.home, atol=1e-6)
        backend.set_torque(True)  # holds the present pose, not the stored goal
        backend.wait(0.5)
        np.testing.assert_allclose(backend.read_positions(), arm.home, atol=1e-3)


def test_hand_guiding_moves_a_limp_arm_and_torque_on_keeps_it() -> None:
    arm = load("wx250s")
    with MujocoBackend(arm) as backend:
        backend.set_torque(False)
        target = np.clip(arm.home + np.radians([40, 20, -30, 45, 30, -60]), arm.lower, arm.upper)
        backend.hand_guide(target)
        backend.wait(1.0)
        np.testing.assert_allclose(backend.read_positions(), target, atol=math.radians(1.0))
        backend.set_torque(True)
        backend.release_hand()
        backend.wait(1.0)
        np.testing.assert_allclose(backend.read_positions(), target, atol=math.radians(1.5))


def test_place_puts_the_arm_at_rest() -> None:
    arm = load("open_manipulator_x")
    with MujocoBackend(arm) as backend:
        q = np.radians([30.0, 20.0, -40.0, 10.0])
        backend.place(q, gripper=arm.gripper.closed)
        np.testing.assert_allclose(backend.read_positions(), q)
        assert backend.read_gripper() == pytest.approx(arm.gripper.closed)
        backend.wait(1.0)
        np.testing.assert_allclose(backend.read_positions(), q, atol=math.radians(0.5))


def test_realtime_paces_to_the_wall_clock() -> None:
    with MujocoBackend(load("planar_2link"), realtime=True) as backend:
        start = time.perf_counter()
        for _ in range(10):
            backend.wait(0.02)
        elapsed = time.perf_counter() - start
    assert 0.18 <= elapsed < 0.5


def test_rejects_a_bad_timestep_and_use_before_connect() -> None:
    arm = load("planar_2link")
    with pytest.raises(ValueError):
        MujocoBackend(arm, timestep=0.0)
    backend = MujocoBackend(arm)
    for call in (backend.now, lambda: backend.wait(0.01), lambda: backend.set_torque(False), backend.read_gripper):
        with pytest.raises(BackendError):
            call()


def _track(arm: armctl.Arm, loop: ServoLoop) -> float:
    """Max joint error (rad) against the gated command while following a smooth 1.5 s joint move."""
    with MujocoBackend(arm, servo_loop=loop) as backend:
        gate = backend.safety_gate(CONTROL_DT)
        q0 = arm.home.copy()
        q1 = np.clip(q0 + np.resize([0.4, 0.3, -0.3, 0.4], arm.n), arm.lower, arm.upper)
        worst = 0.0
        for k in range(1, 201):
            s = min(1.0, k * CONTROL_DT / 1.5)
            command = gate(q0 + (10 * s**3 - 15 * s**4 + 6 * s**5) * (q1 - q0))
            backend.command_positions(command)
            backend.wait(CONTROL_DT)
            worst = max(worst, float(np.abs(backend.read_positions() - command.q).max()))
        return worst


@pytest.mark.parametrize("name", ["open_manipulator_x", "wx250s"])
def test_tuned_servos_track_a_gated_path_and_stock_ones_lag(name: str) -> None:
    arm = load(name)
    tuned, stock = _track(arm, ServoLoop.TUNED), _track(arm, ServoLoop.STOCK)
    assert tuned < math.radians(0.1), f"tuned loop lags {math.degrees(tuned):.3f}°"
    assert stock > 5 * tuned, f"stock loop should lag visibly: {math.degrees(stock):.3f}°"


def test_stock_servos_sag_under_gravity() -> None:
    arm = load("open_manipulator_x")
    pose = np.array([0.0, 0.5, -0.5, 0.0])
    with MujocoBackend(arm, servo_loop="stock") as backend:
        backend.place(pose)
        backend.wait(1.0)
        sag = np.abs(backend.read_positions() - pose)
    assert sag[1] > math.radians(0.5)  # P only: the error that makes the torque gravity needs
