"""Control-loop benchmark (``armctl bench --loop``): what one controller tick costs armctl, on a given backend.

A tick of a live Cartesian motion (a jog or teleop step) is: sample the plan, solve IK warm-started from the
previous tick, pass the result through the safety gate, send it, read the arm back. Everything but the wait for
the next tick is timed (for the twin, ``wait`` is the physics, timed separately as ``physics_us``). Reported:
median and p99 µs of the whole tick and of each part. The goal is a p99 under 1 ms, so 500 Hz is possible.
"""

from __future__ import annotations

import contextlib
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
) -> dict[str, Any]:
    """Time ``ticks`` control ticks of a circle of ``radius`` m traced by the tool on the backend that
    ``with make_backend(arm) as backend`` connects; returns a JSON-serialisable dict (µs)."""
    from armctl.kinematics.ik import default_mask
    from armctl.motion.gate import SafetyGate

    dt = 1.0 / rate_hz
    mask = default_mask(arm)
    parts: dict[str, list[float]] = {"plan_ik_us": [], "gate_us": [], "command_us": [], "read_us": [], "physics_us": []}
    totals: list[float] = []
    with make_backend(arm) as backend:
        q = backend.read_positions()
        gate = SafetyGate(arm, dt)
        gate.reset(q, backend.now())
        centre = arm.fk(q)
        period = 2.0  # s per circle: slow enough for every arm's limits
        for k in range(ticks):
            t0 = time.perf_counter()
            goal = centre.copy()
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
            for key, value in (
                ("plan_ik_us", t1 - t0),
                ("gate_us", t2 - t1),
                ("command_us", t3 - t2),
                ("read_us", t5 - t4),
                ("physics_us", t4 - t3),
            ):
                parts[key].append(value * 1e6)
            totals.append((t3 - t0 + t5 - t4) * 1e6)
    report: dict[str, Any] = {
        "arm": arm.name,
        "backend": label,
        "ticks": ticks,
        "rate_hz": rate_hz,
        "tick_median_us": float(np.median(totals)),
        "tick_p99_us": float(np.percentile(totals, 99)),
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
        # calibration_file=False: a calibration of the physical arm next to the config is not for the emulation
        with DynamixelBackend(arm, port=port, baudrate=arm.bus.baudrate, calibration_file=False) as backend:
            yield backend
