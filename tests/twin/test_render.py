"""Tests of armctl.twin.render: the PNG writer and offscreen pictures of the twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from armctl.twin.render import render, write_png
from tests.helpers import load, read_png


def test_png_writer_round_trips(tmp_path: Path) -> None:
    image = np.random.default_rng(0).integers(0, 256, size=(7, 5, 3), dtype=np.uint8)
    np.testing.assert_array_equal(read_png(write_png(tmp_path / "x.png", image)), image)


def test_render_shows_the_arm(tmp_path: Path) -> None:
    arm = load("open_manipulator_x")
    try:
        home = read_png(render(arm, arm.home, tmp_path / "home.png", 160, 120))
    except Exception as exc:  # no OpenGL context on this machine (no EGL/OSMesa, no display)
        if "gl" in f"{type(exc).__name__} {exc}".lower() or "context" in str(exc).lower():
            pytest.skip(f"no OpenGL context: {exc}")
        raise
    bent = read_png(render(arm, np.radians([60, 60, -60, 30]), tmp_path / "bent.png", 160, 120))
    assert home.shape == (120, 160, 3) and home.std() > 10.0, "blank picture"
    moved = np.any(np.abs(home.astype(int) - bent.astype(int)) > 30, axis=-1).mean()
    assert moved > 0.005, f"only {moved:.2%} of the pixels change when the arm moves"
