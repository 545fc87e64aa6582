"""Teleop's sleep key: ``z`` moves the joints to the arm's ``[poses]`` sleep pose (a joint move, like ``h`` home),
and says so where an arm has no sleep pose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armctl.model.poses import named_pose
from armctl.motion.backend import make_backend
from armctl.motion.controller import Controller
from armctl.motion.teleop import HELP, Teleop
from tests.helpers import load


def run_key(arm, key: str, max_seconds: float = 10.0) -> tuple[Teleop, np.ndarray]:
    """Press ``key`` on a fresh twin at home and tick until the motion ends: the teleop and the final joints."""
    backend = make_backend(arm, "sim")
    backend.connect()
    try:
        teleop = Teleop(Controller(backend))
        teleop.press(key)
        for _ in range(int(max_seconds / teleop.controller.dt)):
            if not teleop.busy:
                break
            teleop.update()
        return teleop, teleop.controller.q
    finally:
        backend.close()


def test_z_goes_to_the_sleep_pose_and_the_help_says_so() -> None:
    arm = load("wx250s")
    teleop, q = run_key(arm, "z")
    assert np.abs(q - named_pose(arm, "sleep")).max() < math.radians(0.5), teleop.message
    assert teleop.message == "sleep: done"
    assert any("z sleep" in line for line in HELP)


def test_z_on_an_arm_without_a_sleep_pose_refuses_without_moving() -> None:
    arm = dataclasses.replace(load("planar_2link"), poses={})
    teleop, q = run_key(arm, "z")
    assert "sleep refused" in teleop.message and "no pose 'sleep'" in teleop.message
    assert np.abs(q - arm.home).max() < 1e-9
