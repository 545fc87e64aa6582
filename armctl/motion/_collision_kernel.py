"""The compiled workspace screen of :mod:`armctl.motion.collision` (numba): the same tests as
:func:`armctl.motion.collision.outside`, for a few configurations at a time, fast enough for every control tick.

Inputs are plain float64/int64 arrays in m and rad, packed once per arm by :func:`armctl.motion.collision.packed`:
body i's offset ``offsets[i]`` (4, 4), its polyline ``paths[path_start[i]:path_start[i + 1]]`` and its sampled
polyline ``dense[dense_start[i]:dense_start[i + 1]]`` (body coordinates), the workspace as numbers (``table_z``
NaN: no table; ``base_height`` 0: no keep-out cylinder), keep-out boxes ``box_lo``/``box_hi`` (B, 3) and the
self-collision pairs (K, 2) (none: no self-collision test). Compiled with ``cache=True``: the first call in a
fresh environment compiles (seconds), later processes load the machine code. ``import armctl`` does not import it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["outside_many", "braking_screen"]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _segment_distance(p0, p1, q0, q1):
    """Distance (m) between segments p0–p1 and q0–q1 (3,): the formula of collision._segment_distances, scalar."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    eps = 1e-18
    safe_a = a if a > eps else 1.0
    safe_e = e if e > eps else 1.0
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
    t = (b * s + f) / safe_e
    if t < 0.0:
        s = min(max(-c / safe_a, 0.0), 1.0)
    elif t > 1.0:
        s = min(max((b - c) / safe_a, 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    if a <= eps:
        s = 0.0
        if e > eps:
            t = min(max(f / safe_e, 0.0), 1.0)
    if e <= eps:
        t = 0.0
        if a > eps:
            s = min(max(-c / safe_a, 0.0), 1.0)
    dx = r[0] + s * d1[0] - t * d2[0]
    dy = r[1] + s * d1[1] - t * d2[1]
    dz = r[2] + s * d1[2] - t * d2[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def _transform(T, points, out):
    for k in range(points.shape[0]):
        for i in range(3):
            out[k, i] = T[i, 0] * points[k, 0] + T[i, 1] * points[k, 1] + T[i, 2] * points[k, 2] + T[i, 3]


@_jit
def _chain_step(T, offset, c, s, z, tmp):
    """T := T · offset · Rz(θ) · Tz(z) in place (c, s = cos θ, sin θ; a revolute joint turns θ with z = 0, a
    prismatic one slides z m with θ = 0), through the scratch matrix ``tmp`` (4, 4)."""
    for i in range(4):
        for j in range(4):
            tmp[i, j] = (
                T[i, 0] * offset[0, j] + T[i, 1] * offset[1, j] + T[i, 2] * offset[2, j] + T[i, 3] * offset[3, j]
            )
    for i in range(4):
        T[i, 0] = c * tmp[i, 0] + s * tmp[i, 1]
        T[i, 1] = -s * tmp[i, 0] + c * tmp[i, 1]
        T[i, 2] = tmp[i, 2]
        T[i, 3] = tmp[i, 3] + z * tmp[i, 2]


@_jit
def outside_many(
    Q,
    offsets,
    paths,
    path_start,
    dense,
    dense_start,
    radius,
    table_z,
    base_x,
    base_y,
    base_radius,
    base_height,
    box_lo,
    box_hi,
    pairs,
    slide,
):
    """(M,) True where the configuration ``Q[m]`` (M, n) rad (m for the joints ``slide`` (n,) marks prismatic)
    leaves the workspace."""
    M, n = Q.shape
    bad = np.zeros(M, dtype=np.bool_)
    world = np.empty((paths.shape[0], 3))
    dense_world = np.empty((dense.shape[0], 3))
    T = np.empty((4, 4))
    tmp = np.empty((4, 4))
    has_table = not math.isnan(table_z)
    has_base = base_height > 0.0 and has_table
    bottom = np.array([base_x, base_y, table_z if has_table else 0.0])
    top = np.array([base_x, base_y, (table_z if has_table else 0.0) + base_height])
    for m in range(M):
        T[:] = 0.0
        for i in range(4):
            T[i, i] = 1.0
        hit = False
        for i in range(n):
            if slide[i]:
                _chain_step(T, offsets[i], 1.0, 0.0, Q[m, i], tmp)
            else:
                _chain_step(T, offsets[i], math.cos(Q[m, i]), math.sin(Q[m, i]), 0.0, tmp)
            p0, p1 = path_start[i], path_start[i + 1]
            pts = world[p0:p1]
            _transform(T, paths[p0:p1], pts)
            if i == 0 or hit:
                continue
            k = p1 - p0
            if has_table:
                lowest = pts[0, 2]
                for a in range(1, k):
                    lowest = min(lowest, pts[a, 2])
                if table_z - (lowest - radius) > 1e-9:
                    hit = True
                    continue
            d0, d1 = dense_start[i], dense_start[i + 1]
            dpts = dense_world[d0:d1]
            transformed = False
            if has_base:
                near = False
                for a in range(max(k - 1, 1)):
                    if _segment_distance(pts[a], pts[min(a + 1, k - 1)], bottom, top) < base_radius + radius:
                        near = True
                        break
                if near:
                    _transform(T, dense[d0:d1], dpts)
                    transformed = True
                    for a in range(d1 - d0):
                        radial = math.hypot(dpts[a, 0] - base_x, dpts[a, 1] - base_y) - base_radius
                        above = dpts[a, 2] - (table_z + base_height)
                        signed = math.hypot(max(radial, 0.0), max(above, 0.0)) + min(max(radial, above), 0.0)
                        if signed < radius:
                            hit = True
                            break
                    if hit:
                        continue
            if box_lo.shape[0] > 0 and not transformed:
                _transform(T, dense[d0:d1], dpts)
            for b in range(box_lo.shape[0]):
                for a in range(d1 - d0):
                    squared, largest = 0.0, -math.inf
                    for j in range(3):
                        d = max(box_lo[b, j] - dpts[a, j], dpts[a, j] - box_hi[b, j])
                        largest = max(largest, d)
                        if d > 0.0:
                            squared += d * d
                    if math.sqrt(squared) + min(largest, 0.0) < radius:
                        hit = True
                        break
                if hit:
                    break
        if not hit:
            for p in range(pairs.shape[0]):
                i, j = pairs[p, 0], pairs[p, 1]
                ki, kj = path_start[i + 1] - path_start[i], path_start[j + 1] - path_start[j]
                for a in range(max(ki - 1, 1)):
                    for b in range(max(kj - 1, 1)):
                        pa0 = world[path_start[i] + a]
                        pa1 = world[path_start[i] + min(a + 1, ki - 1)]
                        pb0 = world[path_start[j] + b]
                        pb1 = world[path_start[j] + min(b + 1, kj - 1)]
                        if _segment_distance(pa0, pa1, pb0, pb1) < 2.0 * radius - 1e-9:
                            hit = True
                            break
                    if hit:
                        break
                if hit:
                    break
        bad[m] = hit
    return bad


@_jit
def braking_screen(q, v, a, dt, *packed):
    """The first of ``q`` (n,) rad and the ticks of its stop — each joint braking from ``v`` (n,) rad/s by ``a``
    (n,) rad/s² × ``dt`` s a tick, as the gate brakes — that leaves the workspace (its index: 0 is ``q``), or -1
    for none; and the points (k + 1, n) checked, one per tick until every joint is at rest."""
    n = q.shape[0]
    last = np.empty(n)
    total = 0
    for j in range(n):
        last[j] = math.floor(abs(v[j]) / (a[j] * dt) + 1e-12)  # the ticks that still move joint j
        total = max(total, int(last[j]))
    samples = np.empty((total + 1, n))
    samples[0] = q
    for k in range(1, total + 1):
        for j in range(n):
            m = min(last[j], float(k))
            speed, step = abs(v[j]), a[j] * dt
            samples[k, j] = q[j] + math.copysign(1.0, v[j]) * dt * (m * speed - step * m * (m + 1.0) / 2.0)
    bad = outside_many(samples, *packed)
    for k in range(total + 1):
        if bad[k]:
            return k, samples
    return -1, samples
