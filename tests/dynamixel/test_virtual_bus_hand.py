"""A hand moving the limp emulated arm along a trajectory file (``VirtualBus(..., hand=Hand(...))``): read through
the real dynamixel-sdk, every servo reports the file's joints (primary and mirrored secondary ticks, the gripper)
at the time it is read, and a Present Velocity that agrees; the hand starts at the first instruction; ``loop``
plays the file back and forth; torque on does not beat the hand on a joint, and the gripper obeys it.

The reference is the file itself: np.interp of its samples at the hand's time, turned into ticks with the config's
zero tick and sign written out here. The hand's time at a read is only known within the interval the read took
(the bus stamps an instruction when it takes it from the pty), so each check allows every position the file
passes through in that interval, plus one tick of rounding: exact on an idle machine, still a real bound on a
loaded one."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

import armctl
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import Hand, VirtualBus
from armctl.motion.trajectory import Trajectory
from tests.helpers import (
    GOAL_POSITION,
    TORQUE_ENABLE,
    SdkReader,
    check_reads,
    file_columns,
    load,
    reference_servos,
    sweep,
)


@pytest.fixture(params=["profile", "twin"])
def hand_bus(request: pytest.FixtureRequest) -> Iterator[tuple[VirtualBus, Trajectory, armctl.Arm]]:
    """A wx250s bus (shoulder and elbow each with a mirrored secondary, a gripper) moved by a hand along
    :func:`sweep`, with the profile model or the twin behind it."""
    arm = load("wx250s")
    trajectory = sweep(arm)
    physics = None
    if request.param == "twin":
        from armctl.twin.bus_physics import TwinPhysics

        assert trajectory.gripper is not None
        physics = TwinPhysics(arm, q0=trajectory.q[0], gripper=float(trajectory.gripper[0]))
    hand = Hand(trajectory, ServoMap.from_arm(arm))
    try:
        with VirtualBus.from_arm(arm, physics=physics, hand=hand) as bus:
            yield bus, trajectory, arm
            assert bus.thread_error is None
    finally:
        if physics is not None:
            physics.close()


def test_every_servo_reports_the_file_at_the_time_it_is_read(hand_bus) -> None:
    bus, trajectory, arm = hand_bus
    assert bus.hand is not None
    reader = SdkReader(bus.port, bus.ids)
    try:
        reads = []
        deadline = time.monotonic() + trajectory.duration + 0.5
        while time.monotonic() < deadline:  # from the first instruction to past the end (held there)
            reads.append(reader.read())
            time.sleep(0.05)
        start = bus.hand.started_at
        assert start is not None and reads[0][0] <= start <= reads[0][1]  # the first instruction started it
        check_reads(trajectory, arm, reads, (start, start))
        # the reads saw the arm move, the secondaries against their primaries
        shoulder = arm.joints[1].servo
        assert shoulder is not None and shoulder.secondary_id is not None
        moved = [r[2][shoulder.id][0] - reads[0][2][shoulder.id][0] for r in reads]
        mirrored = [r[2][shoulder.secondary_id][0] - reads[0][2][shoulder.secondary_id][0] for r in reads]
        assert max(np.abs(moved)) > 200
        np.testing.assert_allclose(mirrored, -np.array(moved), atol=2)
        last = reads[-1][2]
        assert all(vel == 0 for _, vel in last.values())  # held at the end
    finally:
        reader.close()


def test_before_the_first_instruction_the_arm_stands_at_the_first_sample() -> None:
    arm = load("open_manipulator_x")
    trajectory = sweep(arm)
    hand = Hand(trajectory, ServoMap.from_arm(arm))
    with VirtualBus.from_arm(arm, hand=hand) as bus:
        time.sleep(0.3)  # time passes, no instruction comes: direct reads are not instructions
        servos = reference_servos(arm)
        for sid, (column, zero, scale) in servos.items():
            assert bus.servo(sid).read("Present Position") == round(zero + scale * file_columns(trajectory)[0, column])
            assert bus.servo(sid).read("Present Velocity") == 0
        assert hand.started_at is None
        reader = SdkReader(bus.port, [11])
        try:
            before = time.monotonic()
            reader.ping(11)
            after = time.monotonic()
        finally:
            reader.close()
        assert hand.started_at is not None and before <= hand.started_at <= after


def test_a_looping_hand_plays_the_file_forwards_then_backwards() -> None:
    arm = load("open_manipulator_x")
    trajectory = sweep(arm, duration=1.0)
    smap = ServoMap.from_arm(arm)
    once, looping = Hand(trajectory, smap), Hand(trajectory, smap, loop=True)
    for hand in (once, looping):
        hand.start(100.0)
    columns = file_columns(trajectory)
    for elapsed in (0.001, 0.237, 0.5, 0.999):
        s, rate = looping.file_time(100.0 + elapsed)
        assert (s, rate) == pytest.approx((elapsed, 1.0))
        s, rate = looping.file_time(100.0 + 1.0 + elapsed)  # the second pass runs backwards
        assert (s, rate) == pytest.approx((1.0 - elapsed, -1.0))
        s, rate = looping.file_time(100.0 + 2.0 + elapsed)  # and the third forwards again
        assert (s, rate) == pytest.approx((elapsed, 1.0))
        assert once.file_time(100.0 + 1.0 + elapsed) == (1.0, 0.0)  # without --loop: held at the end
    # backwards, the rates are the file's slopes reversed, and the positions never jump
    values, rates = looping.pose(100.0 + 1.0 + 0.2345)
    k = int(np.searchsorted(trajectory.t, 0.7655)) - 1
    slope = (columns[k + 1] - columns[k]) / (trajectory.t[k + 1] - trajectory.t[k])
    np.testing.assert_allclose(rates, -slope)
    np.testing.assert_allclose(
        values, [np.interp(0.7655, trajectory.t, columns[:, j]) for j in range(columns.shape[1])]
    )
    at = 100.0 + np.linspace(0.0, 4.0, 4001)
    path = np.array([looping.pose(x)[0] for x in at])
    step = np.abs(np.diff(path, axis=0)).max()
    fastest = np.abs(np.diff(columns, axis=0) / np.diff(trajectory.t)[:, None]).max()
    assert step <= fastest * 0.001 + 1e-12


def test_torque_on_does_not_beat_the_hand_on_a_joint_and_the_gripper_obeys_it(hand_bus) -> None:
    bus, trajectory, arm = hand_bus
    hand = bus.hand
    waist, gripper = arm.joints[0].servo, arm.gripper.servo if arm.gripper else None
    assert waist is not None and gripper is not None and hand is not None
    reader = SdkReader(bus.port, [waist.id, gripper.id])
    try:
        _, _, now = reader.read()  # starts the hand
        for sid in (waist.id, gripper.id):  # a controller's torque on: Goal Position := Present Position first
            reader.write(sid, GOAL_POSITION, now[sid][0], 4)
            reader.write(sid, TORQUE_ENABLE, 1, 1)
        held = reader.read()[2][gripper.id][0]
        reads = []
        for _ in range(6):
            time.sleep(0.2)
            reads.append(reader.read())
        assert hand.started_at is not None
        start = (hand.started_at, hand.started_at)
        check_reads(trajectory, arm, [(b, a, {waist.id: v[waist.id]}) for b, a, v in reads], start)
        # the gripper holds where it was when torque came on, while the file opens it
        assert all(abs(v[gripper.id][0] - held) <= 1 for _, _, v in reads)
        assert trajectory.gripper is not None and abs(trajectory.gripper[-1] - trajectory.gripper[0]) > 1.0
        reader.write(gripper.id, TORQUE_ENABLE, 0, 1)  # torque off: the hand has it again, where the file is
        check_reads(trajectory, arm, [reader.read()], start)
    finally:
        reader.close()


def test_a_hand_needs_a_file_of_the_arms_joints() -> None:
    arm = load("wx250s")
    other = load("open_manipulator_x")
    with pytest.raises(ValueError, match="joints"):
        Hand(sweep(other), ServoMap.from_arm(arm))
