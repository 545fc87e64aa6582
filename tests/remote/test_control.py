"""The served arm's control loop on the twin, stepped in this thread with the lease on the twin's clock, so the
dead-man and every motion are deterministic: no network, no wall clock."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from armctl.errors import RemoteError
from armctl.motion.controller import Controller
from armctl.motion.planning import relative_goal
from armctl.motion.trajectory import Trajectory
from armctl.remote.control import STREAM_START_TOLERANCE, Job, ServedArm, StateSample
from armctl.remote.lease import Lease
from armctl.remote.requests import GripperRequest, JogRequest, StreamTarget, TorqueRequest
from armctl.twin.backend import MujocoBackend
from tests.helpers import load

ARM = load("wx250s")
DT = 0.01


class Replies:
    def __init__(self) -> None:
        self.items: list[tuple[str, dict[str, Any]]] = []

    def accepted(self, body: dict[str, Any]) -> None:
        self.items.append(("accepted", body))

    def finish(self, status: str, body: dict[str, Any]) -> None:
        self.items.append((status, body))

    @property
    def final(self) -> tuple[str, dict[str, Any]]:
        return self.items[-1]


@pytest.fixture
def served() -> Iterator[tuple[ServedArm, list[StateSample]]]:
    backend = MujocoBackend(ARM)
    backend.connect()
    samples: list[StateSample] = []
    served = ServedArm(backend, Lease(0.2, clock=backend.now), samples.append, rate_hz=1 / DT, log=lambda _: None)
    yield served, samples
    backend.close()


def _relative(dx: float) -> JogRequest:
    return JogRequest(relative=(np.array([dx, 0.0, 0.0]), np.zeros(3), "base"))


def test_a_served_jog_is_the_local_jog(served) -> None:
    arm_served, samples = served
    replies = Replies()
    arm_served.submit(Job("jog", _relative(0.03), replies))
    arm_served.step()
    assert [s for s, _ in replies.items] == ["accepted", "done"]
    body = replies.final[1]
    assert body["pos_err_m"] < 1e-3 and len(body["q"]) == ARM.n
    with MujocoBackend(ARM) as twin:
        local = Controller(twin, rate_hz=1 / DT)
        goal, mask = relative_goal(ARM, local.pose(), [0.03, 0.0, 0.0], np.zeros(3))
        local.move_to(goal, mask=mask)
        assert np.allclose(body["q"], local.q, atol=math.radians(0.01))
        # 0.01 deg at the joints is up to ~0.1 mm at the tool of a 0.46 m arm: the same result, measured twice
        assert np.allclose(body["xyz"], local.pose()[:3, 3], atol=1e-4)
    # the state went out at every tick, and the published pose is the FK of the published joints
    assert len(samples) > 20 and all(np.allclose(s.pose, ARM.fk(s.q)) for s in samples[::10])


def test_one_job_at_a_time_and_unplannable_goals_move_nothing(served) -> None:
    arm_served, _ = served
    far = JogRequest(goal=np.array([[1, 0, 0, 5.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), mask=np.ones(6))
    replies = Replies()
    arm_served.submit(Job("jog", far, replies))
    with pytest.raises(RemoteError) as busy:
        arm_served.submit(Job("jog", _relative(0.01), Replies()))
    assert busy.value.kind == "busy"
    q0 = arm_served.controller.q
    arm_served.step()
    status, body = replies.final
    assert status == "refused" and body["kind"] == "planning" and "not reachable" in body["reason"]
    assert np.allclose(arm_served.controller.q, q0, atol=1e-6)


def test_stop_ends_a_jog_and_the_arm_brakes_within_its_limits(served) -> None:
    arm_served, samples = served
    replies, stop = Replies(), Replies()
    ticks = 0

    def stop_midway(sample: StateSample) -> None:
        nonlocal ticks
        ticks += bool(replies.items)  # counting from the start of the motion (after planning)
        if ticks == 30:
            arm_served.stop("test", stop)

    arm_served._publish = lambda s: (samples.append(s), stop_midway(s))  # type: ignore[method-assign]
    arm_served.submit(Job("jog", _relative(-0.15), replies))
    arm_served.step()
    status, body = replies.final
    assert status == "stopped" and body["reason"] == "test"
    arm_served.step()
    assert stop.final[0] == "done"
    q = np.array([s.q for s in samples])
    assert np.max(np.abs(q[-1] - q[0])) > math.radians(1)  # it moved, short of the goal, then
    assert not samples[-1].moving
    for _ in range(60):  # the servos settle onto the commanded rest, then hold it
        arm_served.step()
    held = np.array([s.q for s in samples[-20:]])
    assert np.ptp(held, axis=0).max() < math.radians(0.02)
    assert np.allclose(held[-1], arm_served.controller.gate.last, atol=math.radians(0.05))


def _stream(arm_served: ServedArm, lease: Lease, token: str | None, steps: int, speed: float, t0: float = 0.0):
    """Stream a waist ramp at ``speed`` rad/s for ``steps`` ticks (touching the lease when ``token``)."""
    q0 = arm_served.controller.q
    for k in range(steps):
        t = t0 + k * DT
        q = q0.copy()
        q[0] += speed * k * DT
        if token is not None:
            lease.check(token)
        arm_served.push_target(StreamTarget(t, q, None))
        arm_served.step()
    return t0 + steps * DT


def test_deadman_brakes_a_moving_stream_within_the_acceleration_limits_and_holds(served) -> None:
    arm_served, samples = served
    lease = arm_served.lease
    token = lease.acquire("streamer")
    _stream(arm_served, lease, token, 60, speed=0.5)
    moving = samples[-1]
    assert moving.moving
    # the client goes silent while its stream (pushed without a lease check) would keep the arm going
    _stream(arm_served, lease, None, 40, speed=0.5, t0=0.6)
    assert lease.state().holder is None  # the dead-man ended the lease ...
    with pytest.raises(RemoteError) as expired:
        lease.check(token)
    assert "expired" in str(expired.value)
    for _ in range(100):
        arm_served.step()
    q = np.array([s.q for s in samples])
    t = np.array([s.t for s in samples])
    # ... and the arm came to rest and holds, short of where the stream was going
    assert not samples[-1].moving
    assert np.ptp(q[-30:, 0]) < math.radians(0.05)
    streamed_until = 0.5 * (0.6 + 0.2)  # the waist when the dead-man tripped (0.2 s into the silence), rad
    assert streamed_until - 0.05 < q[-1, 0] < 0.5 * 0.99  # braked soon after: short of the stream's end
    # measured deceleration of the waist stays within its limit (plus the servo's tracking)
    v = np.diff(q[:, 0]) / np.diff(t)
    a = np.diff(v) / np.diff(t)[1:]
    assert np.max(np.abs(a)) < 1.5 * ARM.max_acceleration[0]


def test_stream_starts_where_the_arm_is_and_ends(served) -> None:
    arm_served, samples = served
    far = arm_served.controller.q
    far[1] += 2 * STREAM_START_TOLERANCE
    with pytest.raises(RemoteError, match="first target"):
        arm_served.push_target(StreamTarget(0.0, far, None))
    end = _stream(arm_served, arm_served.lease, None, 20, speed=0.2)
    arm_served.push_target(StreamTarget(end, None, None, end=True))
    for _ in range(30):
        arm_served.step()
    assert arm_served.status()["streaming"] is False
    assert samples[-1].q[0] == pytest.approx(0.2 * 19 * DT, abs=math.radians(0.05))


def test_trajectory_gripper_and_torque_jobs(served) -> None:
    arm_served, samples = served
    q0 = arm_served.controller.q
    t = np.arange(0, 101) * DT
    q = q0 + np.outer(0.5 * (1 - np.cos(np.pi * t / t[-1])), [0.2, -0.1, 0.1, 0, 0, 0])
    replies = Replies()
    arm_served.submit(Job("trajectory", Trajectory(t, q), replies))
    arm_served.step()
    status, body = replies.final
    assert status == "done" and body["end_error_rad"] < math.radians(0.5)

    replies = Replies()
    arm_served.submit(Job("gripper", GripperRequest(ARM.gripper.closed), replies))
    arm_served.step()
    assert replies.final[0] == "done" and abs(samples[-1].gripper - ARM.gripper.closed) < math.radians(2)

    replies = Replies()
    arm_served.submit(Job("torque", TorqueRequest(False), replies))
    arm_served.step()
    assert replies.final[0] == "done" and arm_served.status()["torque"] is False
    with pytest.raises(RemoteError, match="torque is off"):
        arm_served.submit(Job("jog", _relative(0.01), Replies()))
    arm_served.step()  # limp: read and publish, no command
    arm_served.submit(Job("torque", TorqueRequest(True), Replies()))
    arm_served.step()
    assert arm_served.status()["torque"] is True


def test_a_streams_first_target_on_a_prismatic_joint_is_within_2_mm() -> None:
    """The start tolerance is 2 deg, 2 mm on a prismatic joint (unscaled, a rail's first target could be
    34.9 mm off): 5 mm away is refused in mm, 1.5 mm away starts the stream."""
    rail = load("linear_rail")
    backend = MujocoBackend(rail)
    backend.connect()
    try:
        arm_served = ServedArm(
            backend, Lease(0.2, clock=backend.now), lambda _: None, rate_hz=1 / DT, log=lambda _: None
        )
        q = arm_served.controller.q
        with pytest.raises(RemoteError, match="first target") as far:
            arm_served.push_target(StreamTarget(0.0, q + 0.005, None))
        assert "carriage is 5.0 mm away (at most 2); " in str(far.value)
        arm_served.push_target(StreamTarget(0.0, q + 0.0015, None))
        assert arm_served.status()["streaming"] is True
    finally:
        backend.close()
