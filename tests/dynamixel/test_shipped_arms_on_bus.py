"""Every shipped arm with servos connects over the emulated bus through the real SDK, and moves: its servo models
share one Sync Read/Write layout (the Koch follower mixes XL430-W250 and XL330-M288), their control tables emulate,
and a commanded pose arrives."""

from __future__ import annotations

import math

import numpy as np
import pytest

import armctl
from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.virtual_bus import VirtualBus
from tests.helpers import CONFIGS

SERVO_ARMS = [p for p in CONFIGS if all(j.servo is not None for j in armctl.load_arm(p).joints)]


@pytest.mark.parametrize("path", SERVO_ARMS, ids=[p.stem for p in SERVO_ARMS])
def test_connects_and_reaches_a_commanded_pose(path) -> None:
    arm = armctl.load_arm(path)
    with VirtualBus.from_arm(arm) as bus, DynamixelBackend(arm, port=bus.port, calibration_file=False) as backend:
        gate = backend.safety_gate(0.01)  # the connection's one gate, started from the measured joints
        # 5 deg from where the servos stand (their zero ticks), or 5 mm for a prismatic joint (the rail)
        target = np.clip(backend.read_positions() + math.radians(5.0) * arm.per_radian, arm.lower, arm.upper)
        g0 = backend.read_gripper()
        g1 = None if arm.gripper is None else g0 + math.copysign(math.radians(5.0), arm.gripper.open - g0)
        for _ in range(50):
            backend.command_positions(gate(target, g1))
            backend.wait(0.01)
        reached = backend.read_positions()
        assert np.all(np.abs(reached - target) <= math.radians(0.2) * arm.per_radian), (reached, target)
        if g1 is not None:
            assert backend.read_gripper() == pytest.approx(g1, abs=math.radians(0.2))
