"""Ctrl-C inside compiled (numba) code comes out as a KeyboardInterrupt, so that braking and clean exits see it.

Unwrapped, a SIGINT landing in the gate's workspace screen came out as ``SystemError: CPUDispatcher(braking_screen)
returned a result with an exception set`` (5 times in 5 on a loop of screens): the controller's Ctrl-C handler,
which brakes the arm, missed it, and the CLI printed an internal error."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from armctl.interrupts import interruptible
from armctl.motion.collision import braking_outside
from tests.helpers import load

ARM = load("wx250s")


def _interrupted_while(work: Callable[[], object]) -> None:
    """Run ``work`` over and over until a SIGINT sent from another thread 0.2 s in stops it."""
    work()  # compiled before the clock starts
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    deadline = time.monotonic() + 30.0
    try:
        while time.monotonic() < deadline:
            work()
    finally:
        timer.cancel()
    pytest.fail("no SIGINT arrived")


def test_ctrl_c_in_the_gate_s_workspace_screen_is_a_keyboard_interrupt() -> None:
    q, v = ARM.home.copy(), np.full(ARM.n, 3.0)
    with pytest.raises(KeyboardInterrupt):
        _interrupted_while(lambda: braking_outside(ARM, q, v, ARM.max_acceleration, 0.01))


def test_ctrl_c_in_an_ik_solve_is_a_keyboard_interrupt() -> None:
    goal = ARM.fk(ARM.home + 0.3)
    with pytest.raises(KeyboardInterrupt):
        _interrupted_while(lambda: ARM.ik(goal, q0=ARM.home))


def test_other_errors_pass_through_unchanged() -> None:
    def broken() -> None:
        raise SystemError("something else")

    with pytest.raises(SystemError, match="something else"):
        interruptible(broken)()
