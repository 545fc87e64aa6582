"""Control-loop benchmark (``armctl bench --loop``): what one controller tick costs armctl, on a given backend.

A tick of a live Cartesian motion (a jog or teleop step) is: sample the plan, solve IK warm-started from the
previous tick, pass the result through the safety gate, send it, read the arm back. Everything but the wait for
the next tick is timed (for the twin, ``wait`` is the physics, timed separately as ``physics_us``). Reported:
median and p99 µs of the whole tick and of each part. The goal is a p99 under 1 ms, so 500 Hz is possible.

Jitter: the period between successive commands (wall clock), p99 and max in ms, alone (``period_*_ms``) and again
with a busy neighbour — one process spinning on a CPU beside the loop (``busy_period_*_ms``). On a real-time
backend (the bus) that is the silence the Bus Watchdog sees; the watchdog period must stay well above the max.
The loop runs as the controller's does: :func:`gc.freeze` after setup, buffers preallocated; the garbage
collections during the loop and the longest one (``gc_collections``, ``gc_max_ms``) are reported too.
"""

from __future__ import annotations

import contextlib
import gc
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager as ContextManager
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.backend import Backend

__all__ = ["benchmark_loop", "loop_backends"]


def benchmark_loop(
    arm: Arm,
    make_backend: Callable[[Arm], ContextManager[Backend]],
    *,
    label: str,
    ticks: int = 1000,
    rate_hz: float = 100.0,
    radius: float = 0.03,
    busy_neighbour: bool = True,
) -> dict[str, Any]:
    """Time ``ticks`` control ticks of a circle of ``radius`` m traced by the tool on the backend that
    ``with make_backend(arm) as backend`` connects; returns a JSON-serialisable dict (µs; periods in ms). With
    ``busy_neighbour`` the loop runs a second time beside a process spinning on a CPU, for the jitter under load."""
    report = _run_loop(arm, make_backend, label=label, ticks=ticks, rate_hz=rate_hz, radius=radius)
    if busy_neighbour:
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            loaded = _run_loop(arm, make_backend, label=label, ticks=ticks, rate_hz=rate_hz, radius=radius)
        finally:
            hog.kill()
            hog.wait()
        report["busy_period_p99_ms"] = loaded["period_p99_ms"]
        report["busy_period_max_ms"] = loaded["period_max_ms"]
        report["busy_tick_p99_us"] = loaded["tick_p99_us"]
    return report


def _run_loop(
    arm: Arm,
    make_backend: Callable[[Arm], ContextManager[Backend]],
    *,
    label: str,
    ticks: int,
    rate_hz: float,
    radius: float,
) -> dict[str, Any]:
    from armctl.kinematics.ik import default_mask

    dt = 1.0 / rate_hz
    mask = default_mask(arm)
    names = ("plan_ik_us", "gate_us", "command_us", "read_us", "physics_us")
    parts = {key: np.empty(ticks) for key in names}
    totals, sends = np.empty(ticks), np.empty(ticks)
    with make_backend(arm) as backend:
        q = backend.read_positions()
        gate = backend.safety_gate(dt)
        centre = arm.fk(q)
        goal = centre.copy()
        gc.collect()
        gc.freeze()  # as the controller does: the setup is never scanned again
        pauses: list[float] = []
        started: list[float] = []

        def timed(phase: str, info: dict[str, int]) -> None:  # how long each collection held the loop up
            if phase == "start":
                started.append(time.perf_counter())
            elif started:
                pauses.append(time.perf_counter() - started.pop())

        gc.callbacks.append(timed)
        period = 2.0  # s per circle: slow enough for every arm's limits
        for k in range(ticks):
            t0 = time.perf_counter()
            goal[:] = centre
            phase = 2.0 * np.pi * k * dt / period
            goal[:3, 3] += radius * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0]) * min(1.0, k * dt)
            result = arm.ik(goal, q0=q, mask=mask, max_searches=1)
            t1 = time.perf_counter()
            command = gate(result.q)
            t2 = time.perf_counter()
            backend.command_positions(command)
            t3 = time.perf_counter()
            backend.wait(dt)
            t4 = time.perf_counter()
            q = backend.read_positions()
            t5 = time.perf_counter()
            for key, value in zip(names, (t1 - t0, t2 - t1, t3 - t2, t5 - t4, t4 - t3)):
                parts[key][k] = value * 1e6
            totals[k] = (t3 - t0 + t5 - t4) * 1e6
            sends[k] = t3
        gc.callbacks.remove(timed)
        gc.unfreeze()
    periods = np.diff(sends) * 1e3 if ticks > 1 else np.zeros(1)
    report: dict[str, Any] = {
        "arm": arm.name,
        "backend": label,
        "ticks": ticks,
        "rate_hz": rate_hz,
        "tick_median_us": float(np.median(totals)),
        "tick_p99_us": float(np.percentile(totals, 99)),
        "period_p99_ms": float(np.percentile(periods, 99)),
        "period_max_ms": float(np.max(periods)),
        "gc_collections": len(pauses),
        "gc_max_ms": 1e3 * max(pauses, default=0.0),
    }
    for key, values in parts.items():
        report[key] = float(np.median(values))
    report["max_rate_hz"] = 1e6 / report["tick_p99_us"]
    return report


def loop_backends(arm: Arm) -> list[tuple[str, Callable[[Arm], ContextManager[Backend]]]]:
    """The backends ``armctl bench --loop`` times for ``arm``: the twin, and (arms with servos) the Dynamixel
    backend on a virtual bus (in another process) at the configured baud rate with byte timing emulated."""
    from armctl.twin.backend import MujocoBackend

    backends: list[tuple[str, Callable[[Arm], ContextManager[Backend]]]] = [("sim", MujocoBackend)]
    if all(j.servo is not None for j in arm.joints):
        backends.append(("virtual bus", _on_virtual_bus))
    return backends


@contextlib.contextmanager
def _on_virtual_bus(arm: Arm) -> Iterator[Backend]:
    """A connected Dynamixel backend on a virtual bus served by another process (byte timing emulated)."""
    from armctl.bench.bus import bus_in_subprocess
    from armctl.dynamixel.backend import DynamixelBackend

    with bus_in_subprocess(arm, arm.bus.baudrate) as port:
        # calibration_file=False: a calibration of the physical arm next to the config is not for the emulation;
        # watchdog=None: the bench measures the silences the Bus Watchdog would see, it must not be stopped by them
        with DynamixelBackend(
            arm, port=port, baudrate=arm.bus.baudrate, calibration_file=False, watchdog=None
        ) as backend:
            yield backend
