"""The backend's own last check (defence in depth behind the gate) names a slide's command and limits in mm and
a revolute joint's in degrees, exactly as before."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from armctl.errors import BackendError
from tests.helpers import load
from tests.motion.stub_backend import StubBackend

DT = 0.01


def test_a_command_past_a_slides_limit_is_refused_in_mm() -> None:
    rail = load("linear_rail")  # 0 … 1000 mm
    with StubBackend(rail) as backend:
        gate = backend.safety_gate(DT)
        gate.upper = rail.upper + 1.0  # a forged gate (private state), as an attacker might leave it
        gate._restart(np.array([1.5]))
        gate._q = np.array([1.5])
        with pytest.raises(BackendError) as caught:
            backend.command_positions(gate(np.array([1.5])))
        assert str(caught.value) == (
            "carriage: command 1500.000 mm is outside its limits [0.000, 1000.000] mm; nothing was sent"
        )
        assert backend.sent == []


def test_a_step_too_fast_for_a_slide_is_refused_in_mm() -> None:
    rail = load("linear_rail")
    with StubBackend(rail) as backend:
        gate = backend.safety_gate(DT)
        gate._q = gate._q + 0.1  # the gate believes the carriage is 100 mm further than it is
        with pytest.raises(BackendError) as caught:
            backend.command_positions(gate(gate.last))
        text = str(caught.value)
        assert text.startswith("carriage: command steps 100.000 mm "), text
        budget = re.search(r"velocity limit allows \((\d+\.\d{3}) mm\); nothing was sent$", text)
        assert budget is not None, text
        assert 0.0 < float(budget.group(1)) < 100.0  # within what 40 mm/s allows, far below the step
        assert backend.sent == []


def test_a_revolute_arms_limit_message_is_in_degrees_as_before() -> None:
    arm = load("open_manipulator_x")
    with StubBackend(arm) as backend:
        gate = backend.safety_gate(DT)
        beyond = arm.upper + 0.5
        gate.upper = arm.upper + 1.0
        gate._restart(beyond)
        gate._q = beyond
        with pytest.raises(BackendError) as caught:
            backend.command_positions(gate(beyond))
        name = arm.joint_names[0]
        assert str(caught.value) == (
            f"{name}: command {math.degrees(beyond[0]):.3f} deg is outside its limits "
            f"[{math.degrees(arm.lower[0]):.3f}, {math.degrees(arm.upper[0]):.3f}] deg; nothing was sent"
        )
