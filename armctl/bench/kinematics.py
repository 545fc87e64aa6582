"""Kinematics benchmark: FK and IK speed and IK success per arm, optionally beside Robotics Toolbox's C++ solver.

``run_kinematics_bench(paths)`` returns a report made of plain dicts, lists, strings and numbers (``json.dumps``
takes it as is); ``format_report(report)`` renders it as an aligned text table. What is measured, per arm:

* FK: µs per single call (median over many calls) and configurations/s for one batched call of N = 100 000.
* IK on reachable targets, ``T = fk(q*)`` for random in-limit ``q*`` (fixed seed), each solve started from another
  random in-limit configuration: success rate, median and p90 µs per solve, mean iterations and searches; then
  ``ik_batch`` on the same targets and starts (solves/s). The task is :func:`armctl.kinematics.ik.default_mask`: the full
  pose for 6+ joints, position only below.
* A jog tick: the same targets, each started from ``q*`` plus a uniform perturbation of ±``jog_deg`` per joint
  (clipped to the limits), as when the arm is already near its goal: median iterations and µs.

Success is never the solver's flag: it is recomputed from armctl's FK on the returned ``q`` — position error
below ``pos_tol`` m, rotation error (geodesic angle) below ``rot_tol`` rad when the task includes orientation,
and every joint within its limits. The peer's solutions are judged by the same function.

The peer (``pip install armctl[bench]``, roboticstoolbox-python) gets the same DH table as an ``rtb.DHRobot``
(``RevoluteDH`` or ``RevoluteMDH``, offsets, ``qlim``, base and tool); its forward kinematics must match
``arm.fk`` to 1e-9 or :class:`PeerMismatchError` is raised before anything is timed. Its IK is the C++
``ETS.ik_LM`` with ``joint_limits=True`` and ``tol=1e-12`` (``tol`` bounds ½‖e‖², so ‖e‖ < 1.4e-6: at least
as strict as armctl's criterion), the same task mask, and its own defaults ``ilimit=30``, ``slimit=100``. Its FK
is the C++ ``ETS.eval`` (a (4, 4) array, like ``arm.fk``), with ``DHRobot.fkine`` (Python, ``SE3``) beside it.
The solver is called on ``robot.ets()``, not as ``DHRobot.ik_LM``: in roboticstoolbox 1.5 the latter folds
``robot.tool`` into the goal although ``DHRobot.ets()`` already ends with the tool (the tool counts twice),
and it rebuilds the ETS on every call.
Ratios are armctl time / peer time measured in the same run (> 1: armctl is slower); for batched FK, whose rate
swings several-fold on a shared machine, both are timed alternately and the ratio is the median of the pairs.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import PeerMismatchError
from armctl.kinematics.ik import default_mask
from armctl.model.arm import Arm, DHConvention
from armctl.model.arm_file import load_arm

__all__ = [
    "PeerMismatchError",
    "run_kinematics_bench",
    "bench_arm",
    "verify_solutions",
    "format_report",
    "build_peer_robot",
]

SCHEMA = "armctl.bench.kinematics/1"
PEER_TOL = 1e-12  # ik_LM's tol: a bound on ½‖e‖²
PEER_FK_AGREEMENT = 1e-9  # max |peer FK − arm.fk| (matrix entries) tolerated before timing


# ------------------------------------------------------------------------------------------------ entry


def run_kinematics_bench(
    config_paths: Sequence[str | Path],
    *,
    n_targets: int = 1000,
    seed: int = 0,
    peer: bool = True,
    fk_batch: int = 100_000,
    fk_calls: int = 2000,
    jog_deg: float = 1.0,
    pos_tol: float = 1e-5,
    rot_tol: float = 1e-4,
) -> dict[str, Any]:
    """Benchmark every arm description in ``config_paths``; the report is JSON-serialisable.

    ``n_targets``: IK targets (and jog ticks) per arm; ``fk_batch``: configurations in the batched FK call;
    ``fk_calls``: single FK calls timed; ``jog_deg``: the jog perturbation (deg, uniform per joint); ``pos_tol`` m,
    ``rot_tol`` rad: the success criterion. ``peer``: also run roboticstoolbox-python when it imports; the
    report's ``peer`` says whether it did and, if not, why.
    """
    for name, value in (("n_targets", n_targets), ("fk_batch", fk_batch), ("fk_calls", fk_calls)):
        if value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    rtb = _import_peer() if peer else "disabled (peer=False)"
    peer_info: dict[str, Any] = {
        "name": "roboticstoolbox-python",
        "available": not isinstance(rtb, str),
        "version": None if isinstance(rtb, str) else rtb.__version__,
        "reason": rtb if isinstance(rtb, str) else None,
        "ik": f"ETS.ik_LM (C++), joint_limits=True, tol={PEER_TOL:g}, ilimit=30, slimit=100",
        "fk": "ETS.eval (C++); DHRobot.fkine (Python, SE3)",
    }
    sizes = {"n_targets": n_targets, "seed": seed, "fk_batch": fk_batch, "fk_calls": fk_calls, "jog_deg": jog_deg}
    arms = [
        bench_arm(
            load_arm(p),
            rtb=None if isinstance(rtb, str) else rtb,
            config=str(p),
            n_targets=n_targets,
            seed=seed,
            fk_batch=fk_batch,
            fk_calls=fk_calls,
            jog_deg=jog_deg,
            pos_tol=pos_tol,
            rot_tol=rot_tol,
        )
        for p in config_paths
    ]
    settings = {**sizes, "pos_tol_m": pos_tol, "rot_tol_rad": rot_tol}
    return {"schema": SCHEMA, "settings": settings, "machine": _machine(), "peer": peer_info, "arms": arms}


def _import_peer() -> Any:
    """The ``roboticstoolbox`` module, or a string saying why it cannot be used."""
    try:
        import roboticstoolbox
    except Exception as exc:  # ImportError, or a binary extension built against another numpy
        return f"roboticstoolbox not importable ({type(exc).__name__}: {exc}); pip install 'armctl[bench]'"
    return roboticstoolbox


def _machine() -> dict[str, Any]:
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "executable": sys.executable,
    }


# ----------------------------------------------------------------------------------------------- one arm


@dataclass(frozen=True)
class _Workload:
    """One arm's inputs, drawn once and shared by armctl and the peer. Arrays in rad and (4, 4) poses."""

    mask: NDArray[np.float64]  # task weights [x, y, z, rx, ry, rz]
    targets: NDArray[np.float64]  # (N, 4, 4) = fk(q_true)
    starts: NDArray[np.float64]  # (N, n) random in-limit starts
    jog_starts: NDArray[np.float64]  # (N, n) q_true ± jog, clipped to the limits
    fk_q: NDArray[np.float64]  # (max(fk_batch, fk_calls), n) configurations for FK
    warm_targets: NDArray[np.float64]  # untimed warm-up goals
    warm_starts: NDArray[np.float64]
    check: Callable[[NDArray[np.float64]], NDArray[np.bool_]]  # verify_solutions against ``targets``


def bench_arm(
    arm: Arm,
    *,
    rtb: Any = None,
    config: str | None = None,
    n_targets: int = 1000,
    seed: int = 0,
    fk_batch: int = 100_000,
    fk_calls: int = 2000,
    jog_deg: float = 1.0,
    pos_tol: float = 1e-5,
    rot_tol: float = 1e-4,
) -> dict[str, Any]:
    """One arm's section of the report (see :func:`run_kinematics_bench`); ``rtb`` the peer module or None."""
    rng = np.random.default_rng(seed)  # per arm: an arm's numbers do not depend on which others are benched
    mask = default_mask(arm)
    q_true = arm.random_q(rng, n_targets)
    targets = arm.fk(q_true)
    jog = rng.uniform(-1.0, 1.0, q_true.shape) * math.radians(jog_deg)
    work = _Workload(
        mask=mask,
        targets=targets,
        starts=arm.random_q(rng, n_targets),
        jog_starts=np.clip(q_true + jog, arm.lower, arm.upper),
        fk_q=arm.random_q(rng, max(fk_batch, fk_calls)),
        warm_targets=arm.fk(arm.random_q(rng, 20)),
        warm_starts=arm.random_q(rng, 20),
        check=lambda Q: verify_solutions(arm, targets, Q, mask, pos_tol=pos_tol, rot_tol=rot_tol),
    )
    restart_seeds = rng.integers(0, 2**63, size=n_targets + len(work.warm_targets))  # one per solve

    def armctl_solve(T: NDArray[np.float64], q0: NDArray[np.float64], i: int) -> tuple[Any, int, int, bool]:
        r = arm.ik(T, q0=q0, mask=mask, seed=int(restart_seeds[i]))
        return r.q, r.iterations, r.searches, r.success

    section: dict[str, Any] = {
        "name": arm.name,
        "config": config,
        "n_joints": arm.n,
        "task": "pose" if mask[3:].min() > 0 else "position",
        "mask": mask.tolist(),
        "fk": _bench_fk(arm.fk, work.fk_q, fk_calls, fk_batch),
        "ik": _bench_solves(armctl_solve, work.targets, work.starts, work),
        "ik_batch": _bench_ik_batch(arm, work, seed),
        "jog": _bench_solves(armctl_solve, work.targets, work.jog_starts, work),
        "peer": None,
    }
    if rtb is not None:
        section["peer"] = _bench_peer(arm, rtb, work, fk_calls, fk_batch, section)
    return section


def verify_solutions(
    arm: Arm,
    T_goals: NDArray[np.float64],
    Q: NDArray[np.float64],
    mask: NDArray[np.float64],
    *,
    pos_tol: float = 1e-5,
    rot_tol: float = 1e-4,
) -> NDArray[np.bool_]:
    """Which rows of ``Q`` (N, n) reach ``T_goals`` (N, 4, 4), judged on ``arm.fk(Q)``, not on any solver's word.

    Position: the norm over the masked x, y, z components < ``pos_tol`` m. Rotation, when any rotation weight of
    ``mask`` is positive: the angle of ``R_goalᵀ R`` < ``rot_tol`` rad. And every joint within its limits.
    """
    Q = np.asarray(Q, dtype=float)
    T = arm.fk(Q)
    dp = (T_goals[:, :3, 3] - T[:, :3, 3]) * (mask[:3] > 0)
    ok = (np.linalg.norm(dp, axis=-1) < pos_tol) & arm.within_limits(Q)
    if np.any(mask[3:] > 0):
        R = np.swapaxes(T_goals[:, :3, :3], -1, -2) @ T[:, :3, :3]
        skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1)
        angle = np.arctan2(0.5 * np.linalg.norm(skew, axis=-1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))
        ok &= angle < rot_tol
    return ok & np.all(np.isfinite(Q), axis=-1)


# ---------------------------------------------------------------------------------------------- measures


def _bench_fk(
    fk: Callable[[Any], Any], Q: NDArray[np.float64], calls: int, batch: int | None, repeats: int = 7
) -> dict[str, Any]:
    """Median µs of ``calls`` single calls on different configurations; if ``batch``, the median rate of
    ``repeats`` calls on ``batch`` configurations at once."""
    for q in Q[:50]:
        fk(q)
    seconds = np.empty(calls)
    for i in range(calls):
        q = Q[i]
        t0 = time.perf_counter()
        fk(q)
        seconds[i] = time.perf_counter() - t0
    result: dict[str, Any] = {
        "single_us": _us(np.median(seconds)),
        "calls": calls,
        "single_p90_us": _us(np.percentile(seconds, 90)),
    }
    if batch:
        fk(Q[:1000])
        batch_seconds = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fk(Q[:batch])
            batch_seconds.append(time.perf_counter() - t0)
        result.update(batch_size=batch, batch_per_s=float(batch / np.median(batch_seconds)))
    return result


def _bench_solves(
    solve: Callable[[Any, Any, int], tuple[Any, int, int, bool]],
    targets: NDArray[np.float64],
    starts: NDArray[np.float64],
    work: _Workload,
) -> dict[str, Any]:
    """Time ``solve(T, q0, i) -> (q, iterations, searches, flag)`` one goal at a time; judge with ``work.check``.

    ``i`` is the goal's index; the warm-up solves, untimed, get ``len(targets)`` onwards."""
    n = len(targets)
    for i, (T, q0) in enumerate(zip(work.warm_targets, work.warm_starts)):
        solve(T, q0, n + i)
    Q = np.empty_like(starts)
    seconds, iterations, searches = np.empty(n), np.empty(n), np.empty(n)
    flags = np.empty(n, dtype=bool)
    for i in range(n):
        T, q0 = targets[i], starts[i]
        t0 = time.perf_counter()
        q, iterations[i], searches[i], flags[i] = solve(T, q0, i)
        seconds[i] = time.perf_counter() - t0
        Q[i] = q
    ok = work.check(Q)
    return {
        "n": n,
        "success_rate": float(ok.mean()),
        "flag_rate": float(flags.mean()),
        "claimed_but_failed": int(np.sum(flags & ~ok)),
        "median_us": _us(np.median(seconds)),
        "p90_us": _us(np.percentile(seconds, 90)),
        "mean_us": _us(seconds.mean()),
        "total_s": float(seconds.sum()),
        "mean_iterations": float(iterations.mean()),
        "median_iterations": float(np.median(iterations)),
        "mean_searches": float(searches.mean()),
    }


def _bench_ik_batch(arm: Arm, work: _Workload, seed: int) -> dict[str, Any]:
    """One timed ``arm.ik_batch`` call on all targets and starts, after an untimed warm-up batch."""
    arm.ik_batch(work.warm_targets, q0=work.warm_starts, mask=work.mask, seed=seed)
    t0 = time.perf_counter()
    result = arm.ik_batch(work.targets, q0=work.starts, mask=work.mask, seed=seed)
    seconds = time.perf_counter() - t0
    ok, n = work.check(result.q), len(work.targets)
    return {
        "n": n,
        "success_rate": float(ok.mean()),
        "flag_rate": float(result.success.mean()),
        "claimed_but_failed": int(np.sum(result.success & ~ok)),
        "total_s": float(seconds),
        "per_s": float(n / seconds),
        "mean_iterations": float(result.iterations.mean()),
    }


def _paired_batch_fk(
    ours: Callable[[Any], Any], peer: Callable[[Any], Any], Q: NDArray[np.float64], repeats: int = 7
) -> dict[str, Any]:
    """Batched FK of both, timed alternately: the rate is noisy on a shared machine, the paired ratio less so."""
    ours(Q[:1000]), peer(Q[:1000])
    pairs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ours(Q)
        t1 = time.perf_counter()
        peer(Q)
        pairs.append((t1 - t0, time.perf_counter() - t1))
    t_ours, t_peer = np.array(pairs).T
    return {
        "batch_size": len(Q),
        "batch_per_s": float(len(Q) / np.median(t_peer)),
        "armctl_batch_per_s_paired": float(len(Q) / np.median(t_ours)),
        "batch_time_ratio": float(np.median(t_ours / t_peer)),
    }


def _us(seconds: float) -> float:
    return float(seconds) * 1e6


# -------------------------------------------------------------------------------------------------- peer


def build_peer_robot(arm: Arm, rtb: Any) -> Any:
    """The arm as an ``rtb.DHRobot`` from the same DH table: offsets, ``qlim``, base and tool (SE3)."""
    from spatialmath import SE3

    link = rtb.RevoluteMDH if arm.convention is DHConvention.MODIFIED else rtb.RevoluteDH
    links = [link(a=j.a, alpha=j.alpha, d=j.d, offset=j.theta_offset, qlim=[j.lower, j.upper]) for j in arm.joints]
    return rtb.DHRobot(
        links, name=arm.name, base=SE3(np.array(arm.base), check=False), tool=SE3(np.array(arm.tool), check=False)
    )


def _check_peer_fk(arm: Arm, robot: Any, ets: Any, Q: NDArray[np.float64]) -> float:
    """Max |peer FK − arm.fk| over ``Q`` for both peer FK paths; raises :class:`PeerMismatchError` above 1e-9."""
    Q = np.vstack([Q, arm.lower, arm.upper, arm.home, np.zeros(arm.n)])
    ours = arm.fk(Q)
    worst = 0.0
    for label, peer_fk in (("ETS.eval", ets.eval), ("DHRobot.fkine", lambda q: robot.fkine(q).A)):
        diff = np.array([np.abs(peer_fk(q) - T).max() for q, T in zip(Q, ours)])
        if diff.max() > PEER_FK_AGREEMENT or not np.all(np.isfinite(diff)):
            i = int(np.nanargmax(diff))
            raise PeerMismatchError(
                f"{arm.name}: roboticstoolbox {label} differs from armctl fk by "
                f"{diff[i]:.3g} (> {PEER_FK_AGREEMENT:g}) at q = {Q[i].tolist()} rad; "
                "the DH table was not translated faithfully, refusing to time it"
            )
        worst = max(worst, float(diff.max()))
    return worst


def _bench_peer(
    arm: Arm, rtb: Any, work: _Workload, fk_calls: int, fk_batch: int, ours: dict[str, Any]
) -> dict[str, Any]:
    """The peer on ``work`` (after checking its FK against armctl's), and the ratios to armctl's ``ours``."""
    robot = build_peer_robot(arm, rtb)
    ets = robot.ets()  # base · links · tool
    agreement = _check_peer_fk(arm, robot, ets, work.fk_q[:200])

    def peer_solve(T: NDArray[np.float64], q0: NDArray[np.float64], i: int) -> tuple[Any, int, int, bool]:
        s = ets.ik_LM(T, q0=q0, tol=PEER_TOL, mask=work.mask, joint_limits=True)
        return s.q, s.iterations, s.searches, s.success

    fk = _bench_fk(ets.eval, work.fk_q, fk_calls, batch=None)
    fk.update(_paired_batch_fk(arm.fk, ets.eval, work.fk_q[:fk_batch]))
    fkine = _bench_fk(robot.fkine, work.fk_q, max(fk_calls // 4, 1), batch=None)
    peer = {
        "fk_agreement": agreement,
        "fk": fk,
        "fkine_single_us": fkine["single_us"],
        "ik": _bench_solves(peer_solve, work.targets, work.starts, work),
        "jog": _bench_solves(peer_solve, work.targets, work.jog_starts, work),
    }
    peer["ratios"] = {  # armctl time / peer time
        "fk_single": ours["fk"]["single_us"] / fk["single_us"],
        "fk_batch": fk["batch_time_ratio"],
        "fkine_single": ours["fk"]["single_us"] / fkine["single_us"],
        "ik_median": ours["ik"]["median_us"] / peer["ik"]["median_us"],
        "ik_p90": ours["ik"]["p90_us"] / peer["ik"]["p90_us"],
        "ik_mean": ours["ik"]["mean_us"] / peer["ik"]["mean_us"],
        "ik_batch_vs_sequential": ours["ik_batch"]["total_s"] / peer["ik"]["total_s"],
        "jog_median": ours["jog"]["median_us"] / peer["jog"]["median_us"],
    }
    return peer


# ------------------------------------------------------------------------------------------------ report

# (label, armctl value, peer value, ratio key, format) per row: paths into an arm's section and its "peer" part;
# a row that needs the peer is left out without one.
_ROWS: tuple[tuple[str, str | None, str | None, str | None, str], ...] = (
    ("FK single, median (µs/call)", "fk.single_us", "fk.single_us", "fk_single", "us"),
    ("FK single, DHRobot.fkine (µs/call)", None, "fkine_single_us", "fkine_single", "us"),
    ("FK batch (configs/s)", "fk.batch_per_s", None, None, "rate"),
    (
        "FK batch, alternating with peer (configs/s)",
        "peer.fk.armctl_batch_per_s_paired",
        "fk.batch_per_s",
        "fk_batch",
        "rate",
    ),
    ("IK success (%)", "ik.success_rate", "ik.success_rate", None, "pct"),
    ("IK solver flag wrong (count)", "ik.claimed_but_failed", "ik.claimed_but_failed", None, "int"),
    ("IK median (µs/solve)", "ik.median_us", "ik.median_us", "ik_median", "us"),
    ("IK p90 (µs/solve)", "ik.p90_us", "ik.p90_us", "ik_p90", "us"),
    ("IK mean (µs/solve)", "ik.mean_us", "ik.mean_us", "ik_mean", "us"),
    ("IK mean iterations", "ik.mean_iterations", "ik.mean_iterations", None, "num"),
    ("IK mean searches", "ik.mean_searches", "ik.mean_searches", None, "num"),
    ("IK batch (solves/s; peer: sequential)", "ik_batch.per_s", None, "ik_batch_vs_sequential", "rate"),
    ("IK batch success (%)", "ik_batch.success_rate", None, None, "pct"),
    ("jog success (%)", "jog.success_rate", "jog.success_rate", None, "pct"),
    ("jog median iterations", "jog.median_iterations", "jog.median_iterations", None, "num"),
    ("jog median (µs/solve)", "jog.median_us", "jog.median_us", "jog_median", "us"),
)


def format_report(report: dict[str, Any]) -> str:
    """The report as aligned text: a header, then one table per arm (armctl, peer, armctl/peer time ratio)."""
    s, m, p = report["settings"], report["machine"], report["peer"]
    lines = [
        f"armctl kinematics benchmark (seed {s['seed']}, {s['n_targets']} IK targets, FK batch {s['fk_batch']}, "
        f"jog ±{s['jog_deg']:g}°)",
        f"success = pos_err < {s['pos_tol_m']:g} m, rot_err < {s['rot_tol_rad']:g} rad (pose tasks), within "
        "limits; judged by armctl FK on the returned q",
        f"python {m['python']}, numpy {m['numpy']}, {m['platform']}, {m['cpu_count']} CPUs",
        (
            f"peer: roboticstoolbox-python {p['version']}: {p['ik']}; FK {p['fk']}"
            if p["available"]
            else f"peer: none ({p['reason']})"
        ),
        "ratio = armctl time / peer time, same run (> 1: armctl slower)",
    ]
    for arm in report["arms"]:
        peer = arm["peer"]
        task = "full pose" if arm["task"] == "pose" else "position only"
        lines += [
            "",
            f"{arm['name']}: {arm['n_joints']} joints, {task}"
            + (f" ({arm['config']})" if arm["config"] else "")
            + (f"; peer FK agrees to {peer['fk_agreement']:.1e}" if peer else ""),
        ]
        header = ["metric", "armctl"] + (["rtb", "ratio"] if peer else [])
        table = [header]
        for label, ours_key, peer_key, ratio_key, kind in _ROWS:
            if peer is None and (ours_key is None or ours_key.startswith("peer.")):
                continue
            row = [label, _cell(_get(arm, ours_key), kind)]
            if peer is not None:
                ratio = peer["ratios"].get(ratio_key) if ratio_key else None
                row += [_cell(_get(peer, peer_key), kind), "" if ratio is None else f"{ratio:.2f}"]
            table.append(row)
        widths = [max(len(r[c]) for r in table) for c in range(len(header))]
        for r in table:
            lines.append(
                (
                    "  " + "  ".join(r[0].ljust(widths[0]) if c == 0 else r[c].rjust(widths[c]) for c in range(len(r)))
                ).rstrip()
            )
    return "\n".join(lines)


def _get(section: dict[str, Any], key: str | None) -> Any:
    if key is None:
        return None
    value: Any = section
    for part in key.split("."):
        value = value[part]
    return value


def _cell(value: Any, kind: str) -> str:
    if value is None:
        return ""
    if kind == "us":
        return f"{value:#.3g}" if value < 100 else f"{value:,.0f}"
    if kind == "rate":
        return f"{value:,.0f}"
    if kind == "pct":
        return f"{100.0 * value:.1f}"
    if kind == "int":
        return str(int(value))
    return f"{value:.1f}"
