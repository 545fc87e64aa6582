"""Tests of armctl.twin.bus_physics: the MuJoCo twin behind the virtual bus, driven by the servos' registers."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.twin.bus_physics import TwinPhysics
from tests.helpers import load

CONTROL_DT = 0.02


def test_the_servos_read_the_twin_through_the_servo_map(monkeypatch):
    monkeypatch.setattr(TwinPhysics, "_run", lambda self: None)  # steps only when read: nothing moves in between
    arm = load("wx250s")
    with TwinPhysics(arm) as physics:
        for c in ServoMap.from_arm(arm).channels:
            ticks = physics.read_ticks(c.servo_id)
            q = float(physics.data.qpos[physics.model.joint(c.name).qposadr[0]])
            assert ticks == pytest.approx(c.to_tick_unrounded(q), abs=1e-9), c.label
        assert physics.read_ticks(200) == 2048.0  # a servo the arm does not have: its centre tick
        shoulder = arm.joints[1].servo
        physics.set_ticks(shoulder.id, shoulder.zero_tick + 512)  # moved by hand: 512 ticks = 45 degrees
        assert physics.positions()[1] == pytest.approx(math.pi / 4 * shoulder.direction)
        # the mirrored servo of the joint follows, tick for tick: read beside the primary, so whatever the limp
        # joint sagged since (a read steps the twin up to the wall clock: more on a busy machine) shows in both
        primary = physics.read_ticks(shoulder.id)
        secondary = physics.read_ticks(shoulder.secondary_id)
        along = shoulder.secondary_direction * shoulder.direction  # +1 on the wx250s: its shadow counts as it does
        assert secondary - shoulder.secondary_zero_tick == pytest.approx(
            along * (primary - shoulder.zero_tick), abs=0.05
        )


def test_the_twin_behind_the_bus_answers_with_the_arm_as_it_is_now(monkeypatch):
    """A machine too busy to run the twin's stepping thread (here: it never steps): a read or a goal still brings
    the simulation up to the wall clock, so the servos report where the arm is now, not where it last was."""
    monkeypatch.setattr(TwinPhysics, "_run", lambda self: None)
    arm = load("open_manipulator_x")
    physics = TwinPhysics(arm)
    bus = VirtualBus.from_arm(arm, physics=physics).start()
    backend = DynamixelBackend(arm, port=bus.port, calibration_file=False)
    try:
        backend.connect()
        goal = arm.home + np.radians([20, 0, 0, 0])
        gate = backend.safety_gate(CONTROL_DT)
        for _ in range(int(round(1.5 / CONTROL_DT))):
            backend.command_positions(gate(goal))
            backend.wait(CONTROL_DT)
        assert physics.time > 1.4  # simulated time kept up with the wall clock through the reads and goals alone
        assert np.abs(backend.read_positions() - goal).max() < math.radians(1.0)
    finally:
        backend.close()
        bus.stop()
        physics.close()
    assert bus.thread_error is None, repr(bus.thread_error)
