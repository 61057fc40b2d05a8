"""The row kernels of obstacle avoidance: the link-obstacle pairs' distance bounds, their
order and exact distances, and a pair's distance row."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.mujoco_calls import _check_columns, _geom_distance, _jac, _jac_dot, _ptr

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def _dot3(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True, _nrt=False)
def _segment_distance(p1, q1, p2, q2):
    """Distance between segments p1-q1 and p2-q2 (each a 3-tuple; Ericson, Real-Time
    Collision Detection, 5.1.9), degenerate (point) segments included."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = _dot3(d1x, d1y, d1z, d1x, d1y, d1z)
    e = _dot3(d2x, d2y, d2z, d2x, d2y, d2z)
    f = _dot3(d2x, d2y, d2z, rx, ry, rz)
    eps = 1e-18
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = _dot3(d1x, d1y, d1z, rx, ry, rz)
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = _dot3(d1x, d1y, d1z, d2x, d2y, d2z)
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    wx = rx + s * d1x - t * d2x
    wy = ry + s * d1y - t * d2y
    wz = rz + s * d1z - t * d2z
    return np.sqrt(wx * wx + wy * wy + wz * wz)


@njit(cache=True, _nrt=False)
def _axis_ends(xpos, xmat, g, h):
    """The end points of geom g's local z axis over ±h, as two 3-tuples."""
    ax, ay, az = xmat[g, 2] * h, xmat[g, 5] * h, xmat[g, 8] * h
    x, y, z = xpos[g, 0], xpos[g, 1], xpos[g, 2]
    return (x - ax, y - ay, z - az), (x + ax, y + ay, z + az)


@njit(cache=True, _nrt=False)
def _pair_distance_bounds(links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                         margin, out, order):
    """A lower bound of the distance of every (obstacle, link) geom pair into ``out`` (2-D),
    less ``margin``: exact (the segment distance minus both radii) for spheres and capsules
    (geom types ``sphere`` and ``capsule``; a capsule's axis along its local z, ``xmat``
    row-major, with half-length ``size[1]``), the distance of the bounding spheres for any
    other geom; and into ``order`` the flat pair indices sorted by their bound, closest first
    (stable: ties in pair order, as ``np.argsort(kind="stable")``; a NaN bound first). The
    obstacle rows (eqs. 23-24) take MuJoCo's exact distance only where this bound says a pair
    can matter."""
    nl = links.shape[0]
    for oi in range(obstacles.shape[0]):
        o = obstacles[oi]
        for li in range(nl):
            g = links[li]
            tg, to = gtype[g], gtype[o]
            if (tg == sphere or tg == capsule) and (to == sphere or to == capsule):
                pg, qg = _axis_ends(xpos, xmat, g, gsize[g, 1] if tg == capsule else 0.0)
                po, qo = _axis_ends(xpos, xmat, o, gsize[o, 1] if to == capsule else 0.0)
                b = _segment_distance(pg, qg, po, qo) - gsize[g, 0] - gsize[o, 0]
            else:
                dx = xpos[g, 0] - xpos[o, 0]
                dy = xpos[g, 1] - xpos[o, 1]
                dz = xpos[g, 2] - xpos[o, 2]
                b = np.sqrt(dx * dx + dy * dy + dz * dz) - rbound[g] - rbound[o]
            out[oi, li] = b - margin
    # insertion sort of the pair indices by bound (a few dozen pairs); a NaN bound (a state
    # that is not finite) sorts first, as -inf: such a pair is looked at exactly, never skipped
    for k in range(order.shape[0]):
        v = _sort_key(out[k // nl, k % nl])
        j = k
        while j > 0 and _sort_key(out[order[j - 1] // nl, order[j - 1] % nl]) > v:
            order[j] = order[j - 1]
            j -= 1
        order[j] = k


@njit(cache=True, _nrt=False)
def _sort_key(b):
    return -np.inf if b != b else b


@njit(cache=True, _nrt=False)
def close_pairs(at, hd, links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                margin, bound, order, distmax, row_reach, take, dist, fromto):
    """The pairs an obstacle row can come from, in one call: every pair's lower bound and
    their order (:func:`_pair_distance_bounds`, into ``bound`` and ``order``), then the exact
    distances of those that can matter, at most ``take`` (:func:`_exact_distances`); returns
    how many were taken and the smallest distance among them."""
    _pair_distance_bounds(links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                          margin, bound, order)
    return _exact_distances(at, hd, links, obstacles, bound, order, distmax, row_reach, take,
                            dist, fromto)


@njit(cache=True, _nrt=False)
def _exact_distances(at, hd, links, obstacles, bound, order, distmax, row_reach, take, dist,
                     fromto):
    """MuJoCo's exact distance (``mj_geomDistance``, up to ``distmax``) and witness points
    (link, obstacle) of the (obstacle, link) pairs in ``order`` (their flat indices, closest
    lower ``bound`` first: :func:`_pair_distance_bounds`), into ``dist[k]`` and ``fromto[k]``,
    until the next bound is at least ``distmax``, or beyond both the smallest distance so far
    and ``row_reach`` (the pairs left can change neither the minimum nor the rows), or
    ``take`` pairs were taken. Returns how many were, and the smallest of their distances
    (inf for none; a NaN distance is no minimum)."""
    nl = links.shape[0]
    if fromto.shape[1] != 6 or dist.shape[0] < order.shape[0] \
            or fromto.shape[0] < order.shape[0]:
        raise ValueError("close_pairs: a row of dist and of fromto (6) per pair")
    dmin = np.inf
    k = 0
    for idx in order:
        if k >= take:
            break
        lb = bound[idx // nl, idx % nl]
        if lb >= distmax or (lb > dmin and lb > row_reach):
            break
        d = _geom_distance(at, (hd[0], hd[1], np.int32(links[idx % nl]),
                                np.int32(obstacles[idx // nl]), distmax, _ptr(fromto[k])))
        dist[k] = d
        if d < dmin:
            dmin = d
        k += 1
    return k, dmin


@njit(cache=True, _nrt=False)
def pair_row(at, hd, body, fromto, x_link, x_obs, jac, jacdot, qd, J):
    """One obstacle row (eqs. 23-24) from the pair's witness points ``fromto`` (link, obstacle):
    the translational Jacobian ``jac`` of the link's point (fixed in link body ``body``) and
    its derivative ``jacdot`` (``mj_jac``, ``mj_jacDot``; ``hd``: the model and data), then
    ``J = u_cᵀ J_i`` into ``J``; returns ``(ḋ, u_cᵀ J̇_i q̇)``. ``u_c`` is the unit vector from
    the obstacle's point to the link's; for touching or penetrating geoms (witness points
    closer than 1e-9 m) the line between the geoms' centres ``x_obs`` → ``x_link`` instead."""
    if fromto.shape[0] != 6 or jac.shape[0] != 3 or jacdot.shape[0] != 3:
        raise ValueError("pair_row: fromto of 6 entries, jac and jacdot of 3 rows")
    _check_columns(jac, hd[2])
    _check_columns(jacdot, hd[2])
    _jac(at, (hd[0], hd[1], _ptr(jac), 0, _ptr(fromto), np.int32(body)))
    _jac_dot(at, (hd[0], hd[1], _ptr(jacdot), 0, _ptr(fromto), np.int32(body)))
    dx, dy, dz = fromto[0] - fromto[3], fromto[1] - fromto[4], fromto[2] - fromto[5]
    norm = math.sqrt(_dot3(dx, dy, dz, dx, dy, dz))
    if norm < 1e-9:
        dx, dy, dz = x_link[0] - x_obs[0], x_link[1] - x_obs[1], x_link[2] - x_obs[2]
        norm = math.sqrt(_dot3(dx, dy, dz, dx, dy, dz))
        if norm == 0.0:
            norm = 1.0
    ux, uy, uz = dx / norm, dy / norm, dz / norm
    dd = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    for j in range(J.shape[0]):
        J[j] = ux * jac[0, j] + uy * jac[1, j] + uz * jac[2, j]
        dd += J[j] * qd[j]
        ax += jacdot[0, j] * qd[j]
        ay += jacdot[1, j] * qd[j]
        az += jacdot[2, j] * qd[j]
    return dd, _dot3(ux, uy, uz, ax, ay, az)
