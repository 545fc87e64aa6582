"""Simulation benchmark: how fast the twin runs, per arm (``armctl bench --sim``).

:func:`benchmark_sim` returns a JSON-serialisable dict:

* ``real_time_factor``: simulated seconds per wall second of pure physics (one ``MujocoBackend.wait`` of
  ``sim_seconds`` towards a gated random goal), at ``timestep``.
* ``tick_us`` (median) and ``tick_p90_us``: one control tick = ``command_positions`` + ``wait(control_dt)`` +
  ``read_positions``, with pre-gated commands along a smooth path, and ``loop_real_time_factor`` =
  ``control_dt`` / median tick (how much faster than real time a controller loop at that rate can run).
* ``gate_us``: median cost of one :class:`~armctl.motion.gate.SafetyGate` call, for comparison (not in the tick).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["benchmark_sim"]


def benchmark_sim(
    arm: Arm,
    *,
    timestep: float = 0.002,
    control_dt: float = 0.01,
    sim_seconds: float = 5.0,
    ticks: int = 500,
    seed: int = 0,
) -> dict[str, Any]:
    """Time the twin of ``arm``: physics real-time factor and control-tick cost (see module docstring)."""
    import mujoco

    from armctl.motion.gate import SafetyGate
    from armctl.twin.backend import MujocoBackend

    rng = np.random.default_rng(seed)
    backend = MujocoBackend(arm, timestep=timestep)  # not `with ... as`: Backend.__enter__ is typed as the ABC
    with backend:
        gate = SafetyGate(arm, control_dt)  # a dry run, timed alone; the backend takes only its own gate's commands
        gate.reset(backend.read_positions(), backend.now(), backend.read_gripper())
        own = backend.safety_gate(control_dt)
        goal = arm.random_q(rng)
        commands, gate_times = [], []
        for k in range(ticks):
            if k % 100 == 0:
                goal = arm.random_q(rng)
            t0 = time.perf_counter()
            commands.append(gate(goal))
            gate_times.append(time.perf_counter() - t0)
        # physics only: hold the present pose
        backend.command_positions(own(backend.read_positions()))
        wall = time.perf_counter()
        backend.wait(sim_seconds)
        wall = time.perf_counter() - wall
        tick_times = []
        for dry in commands[:ticks]:
            command = own(dry.q)  # the same stream through the arm's gate (not timed)
            t0 = time.perf_counter()
            backend.command_positions(command)
            backend.wait(control_dt)
            backend.read_positions()
            tick_times.append(time.perf_counter() - t0)
        nv = backend.model.nv
    tick = float(np.median(tick_times))
    return {
        "arm": arm.name,
        "joints": arm.n,
        "dofs": nv,
        "timestep": timestep,
        "control_dt": control_dt,
        "mujoco": mujoco.__version__,
        "sim_seconds": sim_seconds,
        "real_time_factor": sim_seconds / wall,
        "step_us": wall / (sim_seconds / timestep) * 1e6,
        "tick_us": tick * 1e6,
        "tick_p90_us": float(np.percentile(tick_times, 90)) * 1e6,
        "loop_real_time_factor": control_dt / tick,
        "gate_us": float(np.median(gate_times)) * 1e6,
    }
