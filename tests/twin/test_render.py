"""Tests of armctl.twin.render: the PNG writer and offscreen pictures of the twin."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from armctl.twin.render import render, write_png
from tests.helpers import load


def read_png(path: Path) -> np.ndarray:
    """Minimal decoder for what :func:`armctl.twin.render.write_png` writes (8-bit RGB, filter 0)."""
    blob = path.read_bytes()
    assert blob[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(blob):
        length = int.from_bytes(blob[pos : pos + 4], "big")
        kind, body = blob[pos + 4 : pos + 8], blob[pos + 8 : pos + 8 + length]
        assert zlib.crc32(kind + body) == int.from_bytes(blob[pos + 8 + length : pos + 12 + length], "big")
        if kind == b"IHDR":
            size = (int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big"))
            assert body[8:10] == b"\x08\x02"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert np.all(rows[:, 0] == 0)
    return rows[:, 1:].reshape(h, w, 3)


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
