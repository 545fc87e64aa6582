"""Prismatic joints in motion: the gate keeps a slide inside its mm limits (and a margin of k deg as k mm), and
trajectory files carry its column in m under ``# units: rad, m, s`` (files of other arms are unchanged)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl.errors import ParameterError, TrajectoryError
from armctl.motion.gate import SafetyGate, check_margin
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from tests.helpers import DATA, load


def planar() -> armctl.Arm:
    return armctl.load_arm(DATA / "planar_xy_theta.toml")


def test_the_gate_never_sends_a_slide_past_its_mm_limit() -> None:
    rail = load("linear_rail")  # 0 … 1000 mm, 40 mm/s, 200 mm/s²
    gate = SafetyGate(rail, 0.01)
    gate.reset([0.99])
    sent = []
    for _ in range(300):
        command = gate([1.5])  # 500 mm past the end
        sent.append(command.q[0])
        assert command.limited
    assert max(sent) <= 1.0 and sent[-1] == pytest.approx(1.0, abs=1e-12)
    steps = np.diff([0.99, *sent])
    assert np.all(steps <= 0.04 * 0.01 + 1e-15)  # never faster than 40 mm/s


def test_a_margin_of_k_degrees_keeps_a_slide_k_mm_inside() -> None:
    rail = load("linear_rail")
    gate = SafetyGate(rail, 0.01, margin=math.radians(2.0))
    assert gate.upper[0] == pytest.approx(1.0 - 0.002) and gate.lower[0] == pytest.approx(0.002)
    arm = planar()  # mixed: the revolute joint keeps 2 deg
    gate = SafetyGate(arm, 0.01, margin=math.radians(2.0))
    np.testing.assert_allclose(gate.upper, [0.5 - 0.002, 0.3 - 0.002, math.pi - math.radians(2.0)])
    gate.reset(arm.home)
    for _ in range(2000):
        q = gate([-9.0, 9.0, 9.0]).q
    np.testing.assert_allclose(q, [-0.5 + 0.002, 0.3 - 0.002, math.pi - math.radians(2.0)], atol=1e-12)


def test_a_margin_wider_than_a_slide_is_refused_in_mm() -> None:
    check_margin(load("linear_rail"), math.radians(499.0))  # 499 mm each side of 1000 mm: room left
    with pytest.raises(
        ParameterError, match=r"carriage, the narrowest, spans 1000 mm; a margin of k deg keeps it k mm"
    ):
        check_margin(load("linear_rail"), math.radians(500.0))
    # mixed: the narrowest in the margin's terms (1 mm per deg) is the 360 deg revolute joint, not the 600 mm slide
    with pytest.raises(ParameterError, match=r"theta, the narrowest, spans 360 deg\)"):
        check_margin(planar(), math.radians(180.0))


def test_a_trajectory_with_a_prismatic_column_round_trips_in_metres(tmp_path: Path) -> None:
    arm = planar()
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([0.1 * t, -0.05 * t + 0.1, 0.3 * t])
    path = write_trajectory(tmp_path / "xy.csv", arm, Trajectory(t, q), rate_hz=10)
    text = path.read_text()
    assert "# units: rad, m, s\n" in text and "t,x,y,theta\n" in text
    assert "\n0.500000,0.05,0.07500000000000001,0.15\n" in text  # m, m, rad, as repr writes them
    back = read_trajectory(path, arm)
    np.testing.assert_allclose(back.t, t, atol=1e-9)  # times are written to the µs
    np.testing.assert_array_equal(back.q, q)


def test_a_file_without_a_prismatic_joint_keeps_rad_s_and_each_kind_refuses_the_other(tmp_path: Path) -> None:
    wx = load("wx250s")
    path = write_trajectory(tmp_path / "wx.csv", wx, Trajectory(np.array([0.0, 0.1]), np.zeros((2, 6))))
    assert "# units: rad, s\n" in path.read_text()
    assert read_trajectory(path, wx).q.shape == (2, 6)
    arm = planar()
    other = tmp_path / "old.csv"
    other.write_text("# armctl trajectory\n# units: rad, s\nt,x,y,theta\n0,0,0,0\n")
    with pytest.raises(
        TrajectoryError, match=r"units are 'rad, s'; planar_xy_theta's trajectory files are in 'rad, m, s'"
    ):
        read_trajectory(other, arm)


def test_a_sample_past_a_slide_limit_is_refused_in_mm_beyond_2_mm(tmp_path: Path) -> None:
    arm = planar()
    path = tmp_path / "far.csv"
    path.write_text("# units: rad, m, s\nt,x,y,theta\n0,0.5015,0,0\n0.1,0.503,0,0\n")
    with pytest.raises(TrajectoryError, match=r"far\.csv:4:2: x = 503\.00 mm is beyond its upper limit 500\.00 mm"):
        read_trajectory(path, arm)
