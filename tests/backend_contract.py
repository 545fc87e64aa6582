"""The Backend contract, written once: every backend must pass these tests.

Use it by subclassing with a factory::

    class TestMujocoContract(BackendContract):
        def make_backend(self, arm):
            return MujocoBackend(arm)

Tests run on the arms in ``CONTRACT_ARMS`` (override the ``contract_arm`` fixture to change that).
``settle_time`` (s of backend time) is how long a commanded pose may take; ``position_tol`` (rad) how close
"reached" is. The torque-off test needs a joint that gravity loads: ``limp_pose`` per arm names it, with a pose
(clear of the floor) from which it must fall. Besides the protocol, the contract expects ``BackendError`` from a
read before ``connect``/after ``close`` and ``ValueError`` from ``wait`` with a negative time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

import armctl
from armctl.errors import BackendError
from armctl.motion.backend import Backend
from armctl.motion.gate import SafetyGate
from tests.helpers import load

CONTROL_DT = 0.01  # s
CONTRACT_ARMS = ("open_manipulator_x", "wx250s")


class BackendContract:
    """Mixin of contract tests; subclasses provide :meth:`make_backend`."""

    settle_time = 3.0  # s
    position_tol = math.radians(1.0)  # rad
    # arm -> (joint index, a pose in rad that gravity loads it in, clear of the floor): it must sag with torque off
    limp_pose: dict[str, tuple[int, tuple[float, ...]]] = {
        "open_manipulator_x": (1, (0.0, 0.5, -0.5, 0.0)),
        "wx250s": (1, (0.0, 0.5, -0.5, 0.0, 0.0, 0.0)),
    }

    def make_backend(self, arm: armctl.Arm) -> Backend:  # pragma: no cover - provided by subclasses
        raise NotImplementedError

    # fixtures

    @pytest.fixture(params=CONTRACT_ARMS)
    def contract_arm(self, request: pytest.FixtureRequest) -> armctl.Arm:
        """The arm under test; a subclass narrows or widens the set by overriding this fixture."""
        return load(request.param)

    @pytest.fixture
    def backend(self, contract_arm: armctl.Arm) -> Iterator[Backend]:
        backend = self.make_backend(contract_arm)
        backend.connect()
        try:
            yield backend
        finally:
            backend.close()

    # helpers

    def drive_to(self, backend: Backend, target: np.ndarray, seconds: float, gripper: float | None = None) -> None:
        """Gate a constant target for ``seconds`` of backend time at CONTROL_DT, through the backend's own gate."""
        gate = backend.safety_gate(CONTROL_DT)
        for _ in range(int(round(seconds / CONTROL_DT))):
            backend.command_positions(gate(target, gripper))
            backend.wait(CONTROL_DT)

    def inner_target(self, arm: armctl.Arm, fraction: float = 0.25) -> np.ndarray:
        """A pose away from home, well inside the limits."""
        span = arm.upper - arm.lower
        return np.clip(
            arm.home + fraction * 0.5 * span * np.where(np.arange(arm.n) % 2 == 0, 1.0, -1.0),
            arm.lower + 0.1 * span,
            arm.upper - 0.1 * span,
        )

    # the contract

    def test_connect_and_close_are_idempotent(self, contract_arm: armctl.Arm) -> None:
        backend = self.make_backend(contract_arm)
        backend.close()  # closing a backend that never connected is harmless
        backend.connect()
        backend.connect()
        q = backend.read_positions()
        backend.close()
        backend.close()
        assert q.shape == (contract_arm.n,)

    def test_context_manager_connects_and_closes(self, contract_arm: armctl.Arm) -> None:
        with self.make_backend(contract_arm) as backend:
            assert backend.read_positions().shape == (contract_arm.n,)
        with pytest.raises(BackendError):
            backend.read_positions()

    def test_read_before_connect_raises(self, contract_arm: armctl.Arm) -> None:
        with pytest.raises(BackendError):
            self.make_backend(contract_arm).read_positions()

    def test_read_positions_shape_and_units(self, backend: Backend) -> None:
        q = backend.read_positions()
        arm = backend.arm
        assert q.shape == (arm.n,) and q.dtype == np.float64 and np.all(np.isfinite(q))
        assert np.all(q >= arm.lower - 0.02) and np.all(q <= arm.upper + 0.02), "radians, within the limits"
        q[:] = 123.0  # a copy: scribbling on it changes nothing
        assert not np.allclose(backend.read_positions(), 123.0)

    def test_a_read_says_when_it_was_sampled(self, backend: Backend) -> None:
        for _ in range(3):
            backend.wait(0.02)
            before = backend.now()
            backend.read_positions()
            after = backend.now()
            assert before <= backend.measured_at <= after  # on the backend's own clock, within the read

    def test_clock_advances_by_wait(self, backend: Backend) -> None:
        t0 = backend.now()
        backend.wait(0.1)
        assert backend.now() - t0 >= 0.1 - 1e-6
        with pytest.raises(ValueError):
            backend.wait(-0.01)

    def test_commanded_pose_is_reached(self, backend: Backend) -> None:
        target = self.inner_target(backend.arm)
        self.drive_to(backend, target, self.settle_time)
        error = np.abs(backend.read_positions() - target)
        assert error.max() < self.position_tol, f"joint errors {np.degrees(error)} deg"

    def test_gripper(self, backend: Backend) -> None:
        g = backend.arm.gripper
        if g is None:
            assert backend.read_gripper() is None
            return
        start = backend.read_gripper()
        assert start is not None and g.lower - 0.02 <= start <= g.upper + 0.02
        self.drive_to(backend, backend.read_positions(), self.settle_time, gripper=g.closed)
        assert abs(backend.read_gripper() - g.closed) < self.position_tol

    def test_torque_off_goes_limp_and_torque_on_holds(self, backend: Backend) -> None:
        arm = backend.arm
        if arm.name not in self.limp_pose:
            pytest.skip(f"no gravity-loaded pose named for {arm.name}")
        joint, pose = self.limp_pose[arm.name]
        target = np.array(pose)
        self.drive_to(backend, target, self.settle_time)
        loaded = backend.read_positions()
        assert np.abs(loaded - target).max() < self.position_tol
        backend.set_torque(False)
        backend.wait(0.5)
        fallen = backend.read_positions()
        assert abs(fallen[joint] - loaded[joint]) > math.radians(3.0), "torque off: gravity must move the joint"
        # the pose torque-on holds is the one it finds: wait until the limp arm has come to rest (a busy host can
        # stall between reading Present Position and enabling torque, while a still-falling arm goes on falling)
        for _ in range(100):
            backend.wait(0.1)
            now = backend.read_positions()
            if np.abs(now - fallen).max() < math.radians(0.2):
                break
            fallen = now
        backend.set_torque(True)
        held = backend.read_positions()
        backend.wait(1.0)
        drift = np.abs(backend.read_positions() - held)
        assert drift.max() < math.radians(2.0), f"torque on must hold the present pose, drifted {np.degrees(drift)}"

    def test_refuses_ungated_commands(self, backend: Backend) -> None:
        arm = backend.arm
        backend.wait(0.5)  # settled where torque came on (an arm behind a bus may still be swinging at connect)
        before = backend.read_positions()
        with pytest.raises(TypeError):
            backend.command_positions(arm.home.copy())  # type: ignore[arg-type]
        with pytest.raises(TypeError):
            backend.command_positions(list(arm.home))  # type: ignore[arg-type]
        other = load("planar_2link" if arm.n != 2 else "textbook_planar_abc")
        for stranger in (other, arm):  # a gate of another arm, or a second gate of this one: not the arm's gate
            gate = SafetyGate(stranger, CONTROL_DT)
            gate.reset(stranger.home)
            with pytest.raises(BackendError, match="safety_gate"):
                backend.command_positions(gate(stranger.home))
        own = backend.safety_gate(CONTROL_DT)
        stranger_gate = SafetyGate(arm, CONTROL_DT)
        stranger_gate.reset(backend.read_positions())
        with pytest.raises(BackendError, match="another gate"):
            backend.command_positions(stranger_gate(arm.home))
        assert backend.safety_gate(CONTROL_DT) is own  # one gate per connection
        backend.wait(0.2)
        assert np.abs(backend.read_positions() - before).max() < math.radians(1.0)
