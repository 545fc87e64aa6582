"""Shared fixtures (the shipped arm descriptions) and the MuJoCo rendering platform. Helpers: ``tests/helpers.py``."""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL platform when it is first imported: offscreen EGL (Mesa, no display needed) for every
# test, whichever test module imports mujoco first. A machine without EGL makes the picture tests skip.
os.environ.setdefault("MUJOCO_GL", "egl")
# The hundreds of ``armctl`` subprocesses the tests start each import armctl: where PYTHONDONTWRITEBYTECODE is set,
# each would compile all of armctl's source again (about 0.3 s of CPU, more on a loaded machine). Without it the
# first child writes armctl's bytecode to __pycache__ (ignored by git; numba's kernels are cached there too) and
# the others load it; Python checks each cached file against its source's size and time, so an edit recompiles.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)

import pytest

import armctl
from tests.helpers import CONFIG_IDS, CONFIGS


@pytest.fixture(params=CONFIGS, ids=CONFIG_IDS)
def arm(request: pytest.FixtureRequest) -> armctl.Arm:
    """Each shipped arm in turn."""
    return armctl.load_arm(request.param)
