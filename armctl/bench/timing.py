"""Timing benchmark (``armctl bench --timing``): armctl's planned and re-timed motions against time-optimal timing.

:func:`benchmark_timing` measures, per arm, under the arm's own speed and acceleration limits:

* ``joint_move``: :func:`armctl.motion.planning.joint_move`'s duration ÷ the time-optimal duration of the same
  straight joint line (:func:`~armctl.motion.timing.joint_line_duration`, exact), over ``n_moves`` random pairs
  of joint configurations within the limits;
* ``line_move``: :func:`armctl.motion.planning.line_move`'s duration ÷ the time-optimal duration of the same
  path — the plan's own joint samples, timed by :func:`~armctl.motion.timing.time_optimal` — over ``n_moves``
  random reachable goals (the FK of random joints) whose straight line the planner accepts (within
  :data:`_LINE_PASSES` of its re-timing passes). Every time-optimal plan is checked: the safety gate passes it
  unchanged (a dry run at the control period), its :func:`~armctl.motion.timing.tick_usage` is ≤ 1, and its
  tool stays on the line (``max_line_error_mm``);
* ``edits``: a recording of line jogs (``recording="sim-bus"``, the default for arms with a servo on every joint:
  the twin behind emulated servos on a virtual bus in another process, as ``armctl sim-bus`` runs it, in real
  time, so a busy machine shows in it; ``"twin"``: the twin alone, deterministic), then that recording warped by
  20 mm and by 0.1 µm at its middle sample and deformed by a grid (the README's example), each re-timed two
  ways: ``uniform`` (today's ``--retime``: :func:`armctl.edit.path_edit.edit_trajectory` with ``retime=True``) and
  ``local`` (:func:`~armctl.motion.retiming.retime_measured` on the same edited path: smoothed as measured
  samples are, slowed only where needed): the duration factors, the local one's summary, and whether the gate
  passes the local result.

Ratios above 1 mean armctl's motion is slower than the limits require. Durations are whole control ticks.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from armctl.text import table

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.backend import Backend
    from armctl.motion.trajectory import Trajectory

__all__ = ["benchmark_timing", "format_timing", "GRID_EXAMPLE"]

# The README's example grid (tests/data/grid_example.toml): 2 × 2 cells over the path's plane with a 2 cm
# margin, the far corners pulled 1 cm out, the centre vertex lifted 5 mm.
GRID_EXAMPLE: dict[str, Any] = {
    "grid": {
        "divisions": [2, 2],
        "margin": 0.02,
        "corners_by": [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.0], [0.0, 0.01, 0.0]],
        "move": [{"index": [1, 1], "by": [0.0, 0.0, 0.005]}],
    }
}
_JOGS = 2  # line jogs in the recording
# line_move re-times its line at most this many times here: near a singularity today's planner can run away
# (textbook_ball_socket: 0.6 s → 2.1 → 33 → 702 → 14 857 s of IK samples in its 5 passes); such lines count as
# refused, which leaves today's worst cases out of the ratios
_LINE_PASSES = 3
_WARP_NEIGHBOURS = 10  # as armctl warp's default


def benchmark_timing(
    arm: Arm, n_moves: int = 60, seed: int = 0, *, recording: str = "auto", dt: float = 0.01
) -> dict[str, Any]:
    """Measure ``arm``'s planned and re-timed motions against time-optimal timing (see the module docstring);
    ``recording`` is "sim-bus", "twin", "auto" (sim-bus when every joint has a servo, else the twin) or "none"
    (no edits). Returns a JSON-serialisable dict."""
    if recording not in ("auto", "sim-bus", "twin", "none"):
        raise ValueError(f"recording must be 'auto', 'sim-bus', 'twin' or 'none', got {recording!r}")
    if recording == "auto":
        recording = "sim-bus" if all(j.servo is not None for j in arm.joints) else "twin"
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    report: dict[str, Any] = {"arm": arm.name, "moves": n_moves, "dt": dt}
    report["joint_move"] = _joint_moves(arm, rng, n_moves, dt)
    report["line_move"] = _line_moves(arm, rng, n_moves, dt)
    if recording != "none":
        from armctl.errors import BackendError

        try:
            rec, notes = _record(arm, recording, dt, rng)
        except BackendError as exc:  # e.g. the Bus Watchdog stopping a jog on a busy machine (issue 11, item 4)
            report["recording"] = {"source": recording, "error": str(exc)}
            report["edits"] = []
        else:
            report["recording"] = {"source": recording, "samples": len(rec), "duration_s": rec.duration, **notes}
            report["edits"] = _edits(arm, rec, dt)
    report["seconds"] = time.perf_counter() - start
    return report


def format_timing(reports: list[dict[str, Any]]) -> str:
    """The reports of :func:`benchmark_timing` as two tables (moves; edited recordings)."""
    moves = table(
        ["arm", "move", "moves", "median ratio", "worst ratio", "planner median [s]", "optimal median [s]"],
        [
            [
                r["arm"],
                kind,
                m["moves"],
                m["ratio_median"],
                m["ratio_worst"],
                m["planner_median_s"],
                m["optimal_median_s"],
            ]
            for r in reports
            for kind, m in (("joint", r["joint_move"]), ("line", r["line_move"]))
        ],
    )
    text = "planned moves: armctl's duration ÷ the time-optimal duration of the same path, same limits\n" + moves
    rows = [
        [r["arm"], e["edit"], e.get("uniform_factor", "-"), e.get("local_factor", "-"), e.get("local", e.get("error"))]
        for r in reports
        for e in r.get("edits", [])
    ]
    if rows:
        text += "\n\nedited recordings: slowdown to respect the limits, uniform (today) vs local\n" + table(
            ["arm", "edit", "uniform ×", "local ×", "local re-timing"], rows
        )
    return text


# ------------------------------------------------------------------------------------------- moves


def _summary(planner: list[float], optimal: list[float], extra: dict[str, Any]) -> dict[str, Any]:
    p, o = np.array(planner), np.array(optimal)
    ratio = p / o if len(p) else np.array([np.nan])
    return {
        "moves": len(p),
        "ratio_median": float(np.median(ratio)),
        "ratio_p90": float(np.percentile(ratio, 90)) if len(p) else math.nan,
        "ratio_worst": float(np.max(ratio)),
        "planner_median_s": float(np.median(p)) if len(p) else math.nan,
        "optimal_median_s": float(np.median(o)) if len(o) else math.nan,
        **extra,
    }


def _random_joints(arm: Arm, rng: np.random.Generator, fraction: float = 0.9) -> NDArray[np.float64]:
    centre, half = (arm.upper + arm.lower) / 2.0, (arm.upper - arm.lower) / 2.0
    return centre + fraction * half * rng.uniform(-1.0, 1.0, arm.n)


def _joint_moves(arm: Arm, rng: np.random.Generator, n: int, dt: float) -> dict[str, Any]:
    from armctl.errors import PlanningError
    from armctl.motion.planning import joint_move
    from armctl.motion.timing import arm_limits, joint_line_duration

    v, a = arm_limits(arm)
    planner: list[float] = []
    optimal: list[float] = []
    refused = 0
    for _ in range(50 * n):
        if len(planner) == n:
            break
        q0, q1 = _random_joints(arm, rng), _random_joints(arm, rng)
        try:  # a straight joint line between two random poses may pass through the table: refused, counted
            plan = joint_move(arm, q0, q1, dt=dt)
        except PlanningError:
            refused += 1
            continue
        planner.append(plan.duration)
        optimal.append(joint_line_duration(q1 - q0, v, a))
    return _summary(planner, optimal, {"refused_by_planner": refused})


def _line_moves(arm: Arm, rng: np.random.Generator, n: int, dt: float) -> dict[str, Any]:
    from armctl.edit.path_edit import gate_dry_run
    from armctl.errors import PlanningError
    from armctl.motion.planning import line_move
    from armctl.motion.timing import arm_limits, tick_usage, time_optimal

    v, a = arm_limits(arm)
    planner: list[float] = []
    optimal: list[float] = []
    usage: list[float] = []
    line_error: list[float] = []
    solve_ms: list[float] = []
    refused = gate_limited = optimal_failed = 0
    for _ in range(50 * n):
        if len(planner) == n:
            break
        q0 = _random_joints(arm, rng)
        goal = arm.fk(_random_joints(arm, rng))
        try:
            plan = line_move(arm, q0, goal, dt=dt, max_passes=_LINE_PASSES)
        except PlanningError:
            refused += 1
            continue
        t0 = time.perf_counter()
        try:  # TOPP-RA may find the plan's own samples too sharp a path to time at this period: no reference
            best = time_optimal(plan.q, v, a, dt=dt, bounds=(arm.lower, arm.upper))
        except PlanningError:
            optimal_failed += 1
            continue
        solve_ms.append((time.perf_counter() - t0) * 1e3)
        planner.append(plan.duration)
        optimal.append(best.duration)
        usage.append(tick_usage(best.q, dt, v, a))
        line_error.append(_off_line(arm, best.q, arm.fk(q0)[:3, 3], goal[:3, 3]))
        try:
            gate_dry_run(arm, best, dt=dt)
        except PlanningError:
            gate_limited += 1
    return _summary(
        planner,
        optimal,
        {
            "refused_by_planner": refused,
            "optimal_failed": optimal_failed,
            "optimal_gate_limited": gate_limited,
            "optimal_tick_usage_max": float(max(usage, default=0.0)),
            "max_line_error_mm": float(max(line_error, default=0.0)) * 1000.0,
            "optimal_solve_ms_median": float(np.median(solve_ms)) if solve_ms else math.nan,
        },
    )


def _off_line(arm: Arm, q: NDArray[np.float64], p0: NDArray[np.float64], p1: NDArray[np.float64]) -> float:
    """The largest distance (m) of the tool at joints ``q`` (K, n) from the segment ``p0``–``p1``."""
    p = arm.fk(q)[:, :3, 3]
    d = p1 - p0
    length2 = float(d @ d)
    u = np.clip((p - p0) @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(p))
    return float(np.max(np.linalg.norm(p - (p0 + u[:, None] * d), axis=1)))


# ------------------------------------------------------------------------------------------- recordings


_SERVE_TWIN_BUS = """
import pickle, sys
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.twin.bus_physics import TwinPhysics
arm = pickle.load(sys.stdin.buffer)
physics = TwinPhysics(arm)
bus = VirtualBus.from_arm(arm, physics=physics, baudrate=arm.bus.baudrate)
bus.start()
print(bus.port, flush=True)
try:
    sys.stdin.buffer.read()  # until the parent closes the pipe
finally:
    bus.stop()
    physics.close()
"""


@contextlib.contextmanager
def _backend(arm: Arm, source: str) -> Iterator[Backend]:
    """A connected backend: the twin, or servos emulated with the twin behind them (``armctl sim-bus``)."""
    if source == "twin":
        from armctl.twin.backend import MujocoBackend

        with MujocoBackend(arm) as twin:
            yield twin
        return
    from armctl.bench.bus import served_in_subprocess
    from armctl.dynamixel.backend import DynamixelBackend

    with (
        served_in_subprocess(_SERVE_TWIN_BUS, arm, "the emulated servos", stop_timeout=10.0) as port,
        DynamixelBackend(arm, port=port, baudrate=arm.bus.baudrate, calibration_file=False) as backend,
    ):
        yield backend


def _record(arm: Arm, source: str, dt: float, rng: np.random.Generator) -> tuple[Trajectory, dict[str, Any]]:
    """A recording of :data:`_JOGS` straight-line jogs to random reachable goals, as ``jog --record`` writes
    it; and notes on how it was read back."""
    from armctl.errors import PlanningError, TrajectoryError
    from armctl.motion.controller import Controller
    from armctl.motion.planning import line_move
    from armctl.motion.trajectory_file import TrajectoryWriter, read_trajectory

    notes: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "recording.csv"
        with _backend(arm, source) as backend:
            with TrajectoryWriter(path, arm, rate_hz=1.0 / dt, with_gripper=arm.gripper is not None) as writer:
                controller = Controller(backend, rate_hz=1.0 / dt, recorder=writer)
                jogs = 0
                for _ in range(200):
                    if jogs == _JOGS:
                        break
                    goal = arm.fk(_random_joints(arm, rng, 0.6))
                    try:  # as jog plans it (Controller.plan_move), within _LINE_PASSES
                        plan = line_move(controller.plan_arm, controller.q, goal, dt=dt, max_passes=_LINE_PASSES)
                    except PlanningError:
                        continue
                    controller.follow(plan)
                    jogs += 1
        try:
            rec = read_trajectory(path, arm)
        except TrajectoryError as exc:  # armctl refuses some of its own recordings (issue 11): read them raw
            notes["read_refused"] = str(exc)
            rec = _read_raw(path, arm)
    return rec, notes


def _read_raw(path: Path, arm: Arm) -> Trajectory:
    """A trajectory file's samples without validation, clamped into the limits."""
    from armctl.motion.trajectory import Trajectory

    lines = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    data = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    q = np.clip(data[:, 1 : 1 + arm.n], arm.lower, arm.upper)
    gripper = None
    if data.shape[1] > 1 + arm.n and arm.gripper is not None:
        gripper = np.clip(data[:, 1 + arm.n], arm.gripper.lower, arm.gripper.upper)
    return Trajectory(data[:, 0], q, gripper)


def _edits(arm: Arm, rec: Trajectory, dt: float) -> list[dict[str, Any]]:
    """The recording and its edits, each re-timed uniformly (today) and locally."""
    from armctl.edit.deformation_file import parse_deformation
    from armctl.edit.path_edit import edit_trajectory, warp_edit
    from armctl.errors import ArmctlError
    from armctl.motion.trajectory import retime

    mid = len(rec) // 2
    edits: list[tuple[str, Any, str]] = [
        ("warp 20 mm", warp_edit(mid, (0.0, 0.0, 0.02), _WARP_NEIGHBOURS), "keep"),
        ("warp 0.1 um", warp_edit(mid, (0.0, 0.0, 1e-7), _WARP_NEIGHBOURS), "keep"),
        ("grid deform", parse_deformation(GRID_EXAMPLE, "grid_example"), "rotate"),
    ]
    rows = []
    try:
        uniform = retime(arm, rec).duration / rec.duration
        rows.append({"edit": "none (the recording)", "uniform_factor": uniform, **_local(arm, rec, dt)})
    except ArmctlError as exc:
        rows.append({"edit": "none (the recording)", "error": str(exc)})
    for name, edit, orientation in edits:
        try:
            result = edit_trajectory(arm, rec, edit, orientation=orientation, retime=True, dt=dt)
        except ArmctlError as exc:
            rows.append({"edit": name, "error": f"uniform re-timing failed: {exc}"})
            continue
        edited = result.path if result.path is not None else result.trajectory  # at the original timing
        try:
            uniform = retime(arm, edited).duration / edited.duration
        except ArmctlError:
            uniform = math.nan
        row = {"edit": name, "uniform_factor": uniform, "edit_retime_factor": result.retime_factor}
        rows.append({**row, **_local(arm, edited, dt)})
    return rows


def _local(arm: Arm, trajectory: Trajectory, dt: float) -> dict[str, Any]:
    from armctl.edit.path_edit import gate_dry_run
    from armctl.errors import ArmctlError
    from armctl.motion.retiming import retime_measured
    from armctl.motion.timing import arm_limits, tick_usage

    v, a = arm_limits(arm)
    try:
        t0 = time.perf_counter()
        local = retime_measured(arm, trajectory, dt=dt)
        solve_ms = (time.perf_counter() - t0) * 1e3
    except ArmctlError as exc:
        return {"error": f"local re-timing failed: {exc}"}
    try:
        gate_dry_run(arm, local.trajectory, dt=dt)
        gate = True
    except ArmctlError:
        gate = False
    return {
        "local_factor": local.factor,
        "local": local.summary(),
        "local_gate_passes": gate,
        "local_tick_usage": tick_usage(local.trajectory.q, dt, v, a) if local.changed else None,
        "local_max_deviation_deg": math.degrees(local.max_deviation),
        "local_solve_ms": solve_ms,
    }
