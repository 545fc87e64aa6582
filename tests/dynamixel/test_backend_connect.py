"""armctl.dynamixel.backend, the connect path: connecting to an arm that holds itself never releases it.

Issue 11 reported a wx250s on ``armctl sim-bus`` sagging by up to 10 deg for 0.1 s when a connection opened
milliseconds after the previous one closed. Whatever the cause, on a real arm a release at connect drops it: the
twin behind an in-process virtual bus holds a pose, connections open and close back to back (the previous job's
close leaving it holding, ``CloseAction.HOLD``), and every Torque Enable the servos see and the simulated joints
are watched throughout.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.twin.bus_physics import TwinPhysics
from tests.helpers import load

RETRIES = 10  # a loaded machine answers late: the in-process bus shares the interpreter with the test
HOLD_BOUND = math.radians(0.3)  # rad: a holding arm moves less than this (its servo loop settling, not a sag)


class WatchedPhysics(TwinPhysics):
    """The twin, noting every servo whose torque was switched off."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.released: list[int] = []

    def set_torque(self, servo_id: int, on: bool) -> None:
        if not on:
            self.released.append(servo_id)
        super().set_torque(servo_id, on)


@pytest.mark.parametrize("name", ["wx250s", "open_manipulator_x"])
def test_connecting_back_to_back_never_releases_a_holding_arm(name: str) -> None:
    arm = load(name)
    physics = WatchedPhysics(arm)
    bus = VirtualBus.from_arm(arm, physics=physics).start()
    samples: list[np.ndarray] = []
    watching = threading.Event()

    def watch() -> None:
        while watching.is_set():
            samples.append(physics.positions())
            time.sleep(0.001)

    watcher = threading.Thread(target=watch, daemon=True)
    try:
        first = DynamixelBackend(arm, port=bus.port, calibration_file=False, retries=RETRIES)
        first.connect()  # torque on: the arm holds where it powered up (limp at home, at rest)
        dt = 0.02
        gate = first.safety_gate(dt)
        goal = arm.home + np.radians([10.0, 15.0, -10.0, 10.0, 10.0, 0.0][: arm.n])
        for _ in range(int(1.5 / dt)):  # a move away from home, against gravity, ended holding
            first.command_positions(gate(goal))
            first.wait(dt)
        first.close()
        physics.released.clear()
        held = physics.positions()
        watching.set()
        watcher.start()
        for _ in range(3):  # back to back, as jobs follow each other
            backend = DynamixelBackend(arm, port=bus.port, calibration_file=False, retries=RETRIES)
            backend.connect()
            assert backend.torque
            backend.close()
        time.sleep(0.2)  # and a while after the last close
        watching.clear()
        watcher.join(timeout=10.0)
    finally:
        watching.clear()
        bus.stop()
        physics.close()
    assert physics.released == [], "connect switched torque off on servos " + str(sorted(set(physics.released)))
    assert len(samples) > 10
    moved = np.abs(np.array(samples) - held).max(axis=0)
    assert moved.max() < HOLD_BOUND, f"the holding arm moved by {np.round(np.degrees(moved), 2)} deg"
    assert bus.thread_error is None, repr(bus.thread_error)
