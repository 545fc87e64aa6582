"""The trajectory plot's joint panel: revolute joints (and the gripper) on a degree axis, prismatic joints on a
mm axis of their own, each line in its own unit (checked on the figure itself, matplotlib's Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import armctl
from armctl.motion.plot import ReplayMarks, plot_trajectory
from armctl.motion.trajectory import Trajectory
from tests.helpers import DATA, load

pytest.importorskip("matplotlib")


def drawn(arm: armctl.Arm, trajectory: Trajectory, path: Path, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> Any:
    """Plot and keep the figure (plot_trajectory closes it once written): the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kept: list[Any] = []
    monkeypatch.setattr(plt, "close", kept.append)
    written = plot_trajectory(arm, trajectory, path, **kw)
    png = written.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png[16:24] == (1200).to_bytes(4, "big") + (500).to_bytes(4, "big")
    (fig,) = kept
    return fig


def joint_axes(fig: Any) -> list[Any]:
    """The 2-D axes of the joint panel (the 3-D tool path panel has a z axis)."""
    return [ax for ax in fig.axes if not hasattr(ax, "get_zlabel")]


def lines(ax: Any) -> dict[str, np.ndarray]:
    return {line.get_label(): np.asarray(line.get_ydata()) for line in ax.get_lines()}


def test_a_rail_is_plotted_on_a_mm_axis_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rail = load("linear_rail")
    t = np.linspace(0.0, 2.0, 21)
    fig = drawn(rail, Trajectory(t, (0.25 + 0.05 * t)[:, None]), tmp_path / "rail.png", monkeypatch)
    (ax,) = joint_axes(fig)
    assert ax.get_ylabel() == "joint position [mm]"
    np.testing.assert_allclose(lines(ax)["carriage"], 250.0 + 50.0 * t, rtol=0, atol=1e-9)


def test_mixed_joints_get_a_degree_axis_and_a_mm_axis(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    arm = armctl.load_arm(DATA / "planar_xy_theta.toml")  # x, y prismatic; theta revolute
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([0.1 * t, 0.02 + 0 * t, math.radians(30.0) * t])
    q[5, 0] = 0.7  # beyond x's 500 mm: marked on the mm axis
    marks = ReplayMarks(outside=[(5, 0)], note="x beyond its limit", refusal=True)
    fig = drawn(arm, Trajectory(t, q), tmp_path / "xy.png", monkeypatch, marks=marks)
    angles, lengths = joint_axes(fig)
    assert angles.get_ylabel() == "joint angle [deg]" and lengths.get_ylabel() == "joint position [mm]"
    on_deg, on_mm = lines(angles), lines(lengths)
    assert set(on_deg) == {"theta"} and {"x", "y"} <= set(on_mm)
    np.testing.assert_allclose(on_deg["theta"], 30.0 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(on_mm["x"], q[:, 0] * 1000.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(on_mm["y"], 20.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(on_mm["beyond a limit (refused)"], [700.0], rtol=0, atol=1e-9)
    legend = lengths.get_legend()
    assert {text.get_text() for text in legend.get_texts()} >= {"x", "y", "theta", "beyond a limit (refused)"}


def test_a_revolute_arm_keeps_its_one_degree_axis(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    arm = load("wx250s")
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(arm.home, (11, 1))
    q[:, 0] = 0.5 * t
    fig = drawn(arm, Trajectory(t, q), tmp_path / "wx.png", monkeypatch)
    (ax,) = joint_axes(fig)
    assert ax.get_ylabel() == "joint angle [deg]"
    np.testing.assert_allclose(lines(ax)["waist"], np.degrees(0.5 * t), rtol=0, atol=1e-9)
