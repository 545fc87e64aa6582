"""Teleop offers the keys of the arm's task (issue 12, item 3): no roll/yaw keys on the OM-X, pitch keys that work."""

from __future__ import annotations

import math

import numpy as np

from armctl.motion.backend import make_backend
from armctl.motion.controller import Controller
from armctl.motion.teleop import Action, Mode, Teleop, help_lines, offered_axes
from tests.helpers import load


def test_the_om_x_is_offered_position_and_pitch_keys_only() -> None:
    arm = load("open_manipulator_x")
    assert offered_axes(arm) == (0, 1, 2, 4)
    keys = help_lines(arm)[0]
    assert "i/k ±pitch" in keys and "roll" not in keys and "yaw" not in keys
    assert offered_axes(load("wx250s")) == (0, 1, 2, 3, 4, 5)
    assert offered_axes(load("planar_2link")) == (0, 1)


def test_a_roll_key_on_the_om_x_says_why_and_a_pitch_key_pitches() -> None:
    arm = load("open_manipulator_x")
    with make_backend(arm, "sim") as backend:
        teleop = Teleop(Controller(backend), mode=Mode.STEP)
        assert teleop.press("u") is Action.NONE and "controls x, y, z, pitch" in teleop.message
        before = teleop.controller.q
        assert teleop.press("i") is Action.STEP  # +pitch, 5 deg at the default step
        for _ in range(400):
            teleop.update()
            if teleop.status().moving is None:
                break
        q = teleop.controller.q
        turned = (q[1] + q[2] + q[3]) - (before[1] + before[2] + before[3])
        assert abs(turned - math.radians(5.0)) < math.radians(0.5)
        assert np.abs(arm.fk(q)[:3, 3] - arm.fk(before)[:3, 3]).max() < 1e-3  # the tool point stayed
