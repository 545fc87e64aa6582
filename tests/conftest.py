"""Shared fixtures (the shipped arm descriptions) and the MuJoCo rendering platform. Helpers: ``tests/helpers.py``."""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL platform when it is first imported: offscreen EGL (Mesa, no display needed) for every
# test, whichever test module imports mujoco first. A machine without EGL makes the picture tests skip.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

import armctl
from tests.helpers import CONFIG_IDS, CONFIGS


@pytest.fixture(params=CONFIGS, ids=CONFIG_IDS)
def arm(request: pytest.FixtureRequest) -> armctl.Arm:
    """Each shipped arm in turn."""
    return armctl.load_arm(request.param)
