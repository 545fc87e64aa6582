"""The arm's link capsules and the workspace it must stay in: :func:`capsules`, :func:`workspace_violation`.

The capsules are the twin's links (:mod:`armctl.dynamics.bodies` polylines, :func:`armctl.twin.geometry.link_radius`
thick; this layer may not import those, so the same rules are restated here and a test holds the two equal):
body i's polyline runs from its joint origin along the DH row (standard: ``Tz(d)`` then ``Tx(a)``; modified:
``Tx(a)`` then the twisted ``Tz(d)`` of the next row), the last one on to the tool point. Checked against the
arm's :class:`~armctl.model.workspace.Workspace`: the table plane and the base keep-out apply to every body but
the first (the column standing on the base), boxes to every body; with ``self_collision`` two bodies that are
not neighbours (bodies of zero length between them count as joints) must not touch. :func:`outside` (numpy,
vectorised over samples) screens plans; :func:`outside_now` and :func:`braking_outside` run the same tests compiled
(:mod:`armctl.motion._collision_kernel`, numba) for the safety gate's every command. Units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.interrupts import InterruptibleKernels
from armctl.text import fmt_xyz_mm

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.trajectory import Trajectory

__all__ = [
    "link_radius",
    "body_paths",
    "capsules",
    "segment_distance",
    "workspace_violation",
    "first_violation",
    "outside",
    "outside_now",
    "braking_outside",
    "checks_anything",
    "Violation",
]

_SAMPLE_STEP = 2e-3  # m: capsule axes are sampled this finely against cylinders and boxes (distance error ≤ 1 mm)


def link_radius(arm: Arm) -> float:
    """Capsule radius (m) of the links: a tenth of the median link segment, within [1, 4] cm (as the twin draws)."""
    lengths = [abs(v) for j in arm.joints for v in (j.a, j.d) if abs(v) > 1e-9]
    median = sorted(lengths)[len(lengths) // 2] if lengths else 0.1
    return min(max(0.1 * median, 0.01), 0.04)


def _rz(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _joint_motion(arm: Arm, i: int, qi: float) -> NDArray[np.float64]:
    """Joint i's own motion (4, 4): Rz(q) for a revolute joint, Tz(q) for a prismatic one (it slides along z)."""
    if arm.joints[i].prismatic:
        T = np.eye(4)
        T[2, 3] = qi
        return T
    return _rz(qi)


def body_paths(arm: Arm) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Per body i: its offset in the parent ``M_{i−1}·Rz(θoffset_i)`` (4, 4) and its polyline (k, 3) in body
    coordinates, as :func:`armctl.dynamics.bodies.bodies` builds them."""
    M, n = arm.chain_constants, arm.n
    modified = arm.convention.value == "modified"
    offsets, paths = [], []
    for i, joint in enumerate(arm.joints):
        offsets.append(M[i] @ _rz(joint.theta_offset))
        if modified:
            if i + 1 == n:
                points = [np.zeros(3)]
            else:
                nxt = arm.joints[i + 1]  # Rx(α)·Tx(a)·Tz(d): the origin goes to (a, −d sin α, d cos α)
                end = np.array([nxt.a, -nxt.d * math.sin(nxt.alpha), nxt.d * math.cos(nxt.alpha)])
                points = [np.zeros(3), np.array([nxt.a, 0.0, 0.0]), end]
        else:
            # Tz(d)·Tx(a)·Rx(α) at θ = 0: the next origin at (a, 0, d)
            points = [np.zeros(3), np.array([0.0, 0.0, joint.d]), np.array([joint.a, 0.0, joint.d])]
        if i + 1 == n:
            points.append(M[n][:3, 3])
        kept = [points[0]]
        for p in points[1:]:
            if np.linalg.norm(p - kept[-1]) > 1e-9:
                kept.append(p)
        paths.append(np.array(kept))
    return offsets, paths


def capsules(arm: Arm, q: ArrayLike) -> list[NDArray[np.float64]]:
    """Each body's polyline (k, 3) in the world at joints ``q`` (n,) rad; the capsules are these, ``link_radius``
    thick (a single point: a sphere)."""
    offsets, paths = _geometry(arm)
    T, out = np.eye(4), []
    for i, (offset, path, qi) in enumerate(zip(offsets, paths, np.asarray(q, dtype=float))):
        T = T @ offset @ _joint_motion(arm, i, float(qi))
        out.append(path @ T[:3, :3].T + T[:3, 3])
    return out


_CACHE: dict[int, tuple[object, tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]]] = {}


def _geometry(arm: Arm) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    hit = _CACHE.get(id(arm))
    if hit is None or hit[0] is not arm:
        hit = (arm, body_paths(arm))
        _CACHE[id(arm)] = hit
    return hit[1]


def segment_distance(p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike) -> float:
    """The shortest distance (m) between segments p0–p1 and q0–q1 (3,) each (a segment may be a point).

    Closest points by clamped parameters (Ericson, *Real-Time Collision Detection*, 5.1.9)."""
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-18
    if a <= eps and e <= eps:
        return float(np.linalg.norm(r))
    if a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= eps:
            t, s = 0.0, min(max(-c / a, 0.0), 1.0)
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return float(np.linalg.norm(p0 + s * d1 - (q0 + t * d2)))


def _polyline_distance(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Shortest distance between two polylines (k, 3), (m, 3) (a single point is a polyline of one)."""
    sa = [(a[i], a[i + 1]) for i in range(len(a) - 1)] or [(a[0], a[0])]
    sb = [(b[i], b[i + 1]) for i in range(len(b) - 1)] or [(b[0], b[0])]
    return min(segment_distance(p0, p1, q0, q1) for p0, p1 in sa for q0, q1 in sb)


_DENSE: dict[tuple[int, int], tuple[object, NDArray[np.float64]]] = {}


def _dense_cached(arm: Arm, i: int) -> NDArray[np.float64]:
    """Body i's polyline (body coordinates) sampled by :func:`_dense`, kept per arm."""
    hit = _DENSE.get((id(arm), i))
    if hit is None or hit[0] is not arm:
        hit = (arm, _dense(_geometry(arm)[1][i]))
        _DENSE[(id(arm), i)] = hit
    return hit[1]


def _dense(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """The polyline's points every ≤ _SAMPLE_STEP m, ends included."""
    points = [path[:1]]
    for p0, p1 in zip(path[:-1], path[1:]):
        m = max(1, int(math.ceil(float(np.linalg.norm(p1 - p0)) / _SAMPLE_STEP)))
        u = np.linspace(0.0, 1.0, m + 1)[1:, None]
        points.append(p0 + u * (p1 - p0))
    return np.concatenate(points)


def _neighbours(paths: list[NDArray[np.float64]]) -> list[tuple[int, int]]:
    """Pairs (i, j) of bodies that are not neighbours: j > i + 1, with some body of nonzero length between."""
    pairs = []
    for i in range(len(paths)):
        for j in range(i + 2, len(paths)):
            if any(len(paths[k]) > 1 for k in range(i + 1, j)):
                pairs.append((i, j))
    return pairs


@dataclass(frozen=True)
class Violation:
    """Where a configuration leaves the workspace: ``what`` in words, at the world ``point`` (3,) m."""

    what: str
    point: NDArray[np.float64]

    def describe(self) -> str:
        return f"{self.what} at {fmt_xyz_mm(self.point)}"


def _violation(arm: Arm, q: ArrayLike) -> Violation | None:
    ws = arm.workspace
    world = capsules(arm, q)
    r = link_radius(arm)
    names = arm.joint_names
    base_xy = arm.base[:2, 3]
    for i, path in enumerate(world):
        link = f"the {names[i]} link" if i + 1 < arm.n else f"the tool ({names[i]} link)"
        link += f", {r * 1000:.0f} mm in radius,"
        if i == 0:
            continue  # the column standing on the base
        if ws.table_z is not None:
            k = int(np.argmin(path[:, 2]))
            depth = ws.table_z - (path[k, 2] - r)
            if depth > 1e-9:
                return Violation(f"{link} is {depth * 1000:.1f} mm into the table (z = {ws.table_z:.3f} m)", path[k])
        if ws.base_height > 0.0 or ws.boxes:
            dense = _dense(path)
        if ws.base_height > 0.0 and ws.table_z is not None:
            radial = np.linalg.norm(dense[:, :2] - base_xy, axis=1) - ws.base_radius
            above = dense[:, 2] - (ws.table_z + ws.base_height)
            outside = np.hypot(np.maximum(radial, 0.0), np.maximum(above, 0.0))
            inside = np.minimum(np.maximum(radial, above), 0.0)
            k = int(np.argmin(outside + inside))
            if outside[k] + inside[k] < r:
                return Violation(f"{link} enters the keep-out around the base", dense[k])
        for box in ws.boxes:
            d = np.maximum(box.lo - dense, dense - box.hi)
            dist = np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)
            k = int(np.argmin(dist))
            if dist[k] < r:
                return Violation(f"{link} enters the keep-out box {box.name!r}", dense[k])
    if ws.self_collision:
        for i, j in _neighbours(world):
            if _polyline_distance(world[i], world[j]) < 2.0 * r - 1e-9:
                return Violation(f"the {names[i]} and {names[j]} links collide", world[j][0])
    return None


def workspace_violation(arm: Arm, q: ArrayLike) -> str | None:
    """Why the arm at joints ``q`` (n,) rad is outside its workspace (in words, with where), or None if it is not:
    the one check plans and streams share."""
    v = _violation(arm, q)
    return None if v is None else v.describe()


def first_violation(arm: Arm, trajectory: Trajectory) -> tuple[int, str] | None:
    """The first sample (index, reason) of ``trajectory`` that enters the workspace's keep-outs, or None.

    A trajectory that *starts* outside (an arm resting on the table, say) may leave it: its leading samples
    are not counted, but once clear it must stay clear. Screened for all samples at once (:func:`outside`),
    the first offender then described by :func:`workspace_violation`."""
    bad = outside(arm, trajectory.q)
    clear = np.flatnonzero(~bad)
    if not len(clear):
        return None
    after = np.flatnonzero(bad[clear[0] :])
    if not len(after):
        return None
    k = int(clear[0] + after[0])
    why = workspace_violation(arm, trajectory.q[k])
    assert why is not None  # the screen and the description are the same tests
    return k, why


def outside(arm: Arm, Q: ArrayLike) -> NDArray[np.bool_]:
    """For joints ``Q`` (N, n) rad: (N,) True where the arm leaves its workspace (as :func:`workspace_violation`,
    vectorised over the samples)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    N = len(Q)
    ws = arm.workspace
    offsets, paths = _geometry(arm)
    r = link_radius(arm)
    bad = np.zeros(N, dtype=bool)
    T = np.broadcast_to(np.eye(4), (N, 4, 4))
    world: list[NDArray[np.float64]] = []
    base_xy = arm.base[:2, 3]
    for i, (offset, path) in enumerate(zip(offsets, paths)):
        motion = np.zeros((N, 4, 4))  # the joint's own motion: Rz(q), or Tz(q) for a prismatic joint
        if arm.joints[i].prismatic:
            motion[:, 0, 0] = motion[:, 1, 1] = 1.0
            motion[:, 2, 3] = Q[:, i]
        else:
            c, sn = np.cos(Q[:, i]), np.sin(Q[:, i])
            motion[:, 0, 0], motion[:, 0, 1], motion[:, 1, 0], motion[:, 1, 1] = c, -sn, sn, c
        motion[:, 2, 2] = motion[:, 3, 3] = 1.0
        T = T @ offset @ motion
        pts = np.einsum("nij,kj->nki", T[:, :3, :3], path) + T[:, None, :3, 3]  # (N, k, 3)
        world.append(pts)
        if i == 0:
            continue
        if ws.table_z is not None:
            bad |= ws.table_z - (pts[:, :, 2].min(axis=1) - r) > 1e-9
        dense = _dense_cached(arm, i)
        if ws.base_height > 0.0 and ws.table_z is not None:
            # the cylinder lies inside the capsule of its own radius about its axis: only links that come that
            # close need the sampled test
            bottom = np.array([base_xy[0], base_xy[1], ws.table_z])
            top = bottom + [0.0, 0.0, ws.base_height]
            near = np.zeros(N, dtype=bool)
            for a in range(max(len(path) - 1, 1)):
                p0, p1 = pts[:, a], pts[:, min(a + 1, len(path) - 1)]
                near |= _segment_distances(
                    p0, p1, np.broadcast_to(bottom, p0.shape), np.broadcast_to(top, p0.shape)
                ) < (ws.base_radius + r)
            if near.any():
                Tn = T[near]
                dpts = np.einsum("nij,kj->nki", Tn[:, :3, :3], dense) + Tn[:, None, :3, 3]
                radial = np.linalg.norm(dpts[:, :, :2] - base_xy, axis=2) - ws.base_radius
                above = dpts[:, :, 2] - (ws.table_z + ws.base_height)
                signed = np.hypot(np.maximum(radial, 0.0), np.maximum(above, 0.0)) + np.minimum(
                    np.maximum(radial, above), 0.0
                )
                bad[near] |= signed.min(axis=1) < r
        if ws.boxes:
            dpts = np.einsum("nij,kj->nki", T[:, :3, :3], dense) + T[:, None, :3, 3]
        for box in ws.boxes:
            d = np.maximum(box.lo - dpts, dpts - box.hi)
            dist = np.linalg.norm(np.maximum(d, 0.0), axis=2) + np.minimum(d.max(axis=2), 0.0)
            bad |= dist.min(axis=1) < r
    if ws.self_collision:
        for i, j in _neighbours(paths):
            for a in range(max(len(paths[i]) - 1, 1)):
                for b in range(max(len(paths[j]) - 1, 1)):
                    p0, p1 = world[i][:, a], world[i][:, min(a + 1, len(paths[i]) - 1)]
                    q0, q1 = world[j][:, b], world[j][:, min(b + 1, len(paths[j]) - 1)]
                    bad |= _segment_distances(p0, p1, q0, q1) < 2.0 * r - 1e-9
    return bad


def checks_anything(arm: Arm) -> bool:
    """Whether ``arm``'s workspace has anything to check: a table, boxes, or self-collision (a keep-out cylinder
    comes only with a table)."""
    ws = arm.workspace
    return ws.table_z is not None or bool(ws.boxes) or ws.self_collision


def outside_now(arm: Arm, Q: ArrayLike) -> NDArray[np.bool_]:
    """:func:`outside` for the few configurations ``Q`` (M, n) rad of one control tick, compiled (numba): the same
    tests, ~100× faster for one configuration. The first call in a fresh environment compiles for a few seconds."""

    Q = np.array(Q, dtype=float, order="C", ndmin=2)  # a writable copy: one compiled signature, whatever the input
    return _kernels().outside_many(Q, *_packed(arm))


def braking_outside(
    arm: Arm, q: NDArray[np.float64], v: NDArray[np.float64], a: NDArray[np.float64], dt: float
) -> NDArray[np.float64] | None:
    """The first configuration (n,) rad of joints at ``q`` (n,) rad and of their stop from ``v`` (n,) rad/s —
    each joint braking by ``a`` (n,) rad/s² × ``dt`` s a tick, every tick until all are at rest — that leaves
    ``arm``'s workspace (as :func:`outside`), or None: one compiled call a tick."""
    k, samples = _kernels().braking_screen(
        np.array(q, dtype=float), np.array(v, dtype=float), np.array(a, dtype=float), float(dt), *_packed(arm)
    )
    return None if k < 0 else samples[k]


_PACKED: dict[int, tuple[object, tuple[object, ...]]] = {}
_KERNELS: InterruptibleKernels | None = None


def _kernels() -> InterruptibleKernels:
    """:mod:`armctl.motion._collision_kernel` (numba: imported on first use), its calls interruptible by Ctrl-C."""
    global _KERNELS
    if _KERNELS is None:
        from armctl.motion import _collision_kernel

        _KERNELS = InterruptibleKernels(_collision_kernel)
    return _KERNELS


def _packed(arm: Arm) -> tuple[object, ...]:
    """The arm's capsules and workspace as the compiled screen's plain arrays (see its module), kept per arm."""
    hit = _PACKED.get(id(arm))
    if hit is None or hit[0] is not arm:
        offsets, paths = _geometry(arm)
        ws = arm.workspace
        dense = [_dense_cached(arm, i) for i in range(arm.n)]
        starts = np.cumsum([0] + [len(p) for p in paths]).astype(np.int64)
        dense_starts = np.cumsum([0] + [len(d) for d in dense]).astype(np.int64)
        boxes = ws.boxes
        box_lo = np.array([b.lo for b in boxes], dtype=float).reshape(-1, 3)
        box_hi = np.array([b.hi for b in boxes], dtype=float).reshape(-1, 3)
        pairs = np.array(_neighbours(paths) if ws.self_collision else [], dtype=np.int64).reshape(-1, 2)
        arrays = (
            np.ascontiguousarray(np.array(offsets, dtype=float)),
            np.ascontiguousarray(np.concatenate(paths), dtype=float),
            starts,
            np.ascontiguousarray(np.concatenate(dense), dtype=float),
            dense_starts,
            float(link_radius(arm)),
            math.nan if ws.table_z is None else float(ws.table_z),
            float(arm.base[0, 3]),
            float(arm.base[1, 3]),
            float(ws.base_radius),
            float(ws.base_height),
            np.ascontiguousarray(box_lo),
            np.ascontiguousarray(box_hi),
            pairs,
            np.array([j.prismatic for j in arm.joints], dtype=np.bool_),
        )
        hit = (arm, arrays)
        _PACKED[id(arm)] = hit
    return hit[1]


def _segment_distances(
    p0: NDArray[np.float64], p1: NDArray[np.float64], q0: NDArray[np.float64], q1: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`segment_distance` for N segment pairs (N, 3) each, vectorised."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.einsum("ij,ij->i", d1, d1), np.einsum("ij,ij->i", d2, d2)
    b, c, f = np.einsum("ij,ij->i", d1, d2), np.einsum("ij,ij->i", d1, r), np.einsum("ij,ij->i", d2, r)
    eps = 1e-18
    safe_a, safe_e = np.where(a > eps, a, 1.0), np.where(e > eps, e, 1.0)
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.where(denom > eps, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    low, high = t < 0.0, t > 1.0
    s = np.where(low, np.clip(-c / safe_a, 0.0, 1.0), np.where(high, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments: a point against a segment, or two points
    point_p, point_q = a <= eps, e <= eps
    s = np.where(point_p, 0.0, np.where(point_q, np.clip(-c / safe_a, 0.0, 1.0), s))
    t = np.where(point_q, 0.0, np.where(point_p, np.clip(f / safe_e, 0.0, 1.0), t))
    return np.linalg.norm(p0 + s[:, None] * d1 - (q0 + t[:, None] * d2), axis=1)
