"""The row kernels of the joint-limit and singularity avoidance: the joints' depths into their
buffers, and the singular split's basis and rotated rows."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hqp_bench.kernels.build import require_keyed_cache

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def joint_depths(q, lo_edge, hi_edge, buffer, u):
    """How far each joint is into its nearer buffer, in buffers, into ``u``
    (:meth:`hqp_bench.limits.joint_limit.JointLimitAvoidance.depth`: the same operations, and
    Python's ``max``, which keeps the first of equals); returns the largest (-inf for none)."""
    if lo_edge.shape[0] != q.shape[0] or hi_edge.shape[0] != q.shape[0] \
            or u.shape[0] != q.shape[0]:
        raise ValueError("joint_depths: an edge of each side and a depth per joint")
    largest = -np.inf
    for i in range(q.shape[0]):
        below = (lo_edge[i] - q[i]) / buffer
        above = (q[i] - hi_edge[i]) / buffer
        d = above if above > below else below
        u[i] = d
        if i == 0 or d > largest:
            largest = d
    return largest


@njit(cache=True, _nrt=False)
def complete_q(J, perm, Q_prev, Q, W):
    """The complete orthogonal factor Q (m, m) of ``J[:, perm] = Q R`` (m <= n) by Householder
    reflections, LAPACK's (dgeqr2 / dlarfg: ``R[j, j] = -sign(α) ‖x‖``; dorg2r), so Q is
    LAPACK's up to rounding; each column's sign then flipped where its dot product with
    ``Q_prev``'s is negative, if ``Q_prev`` has m rows (eq. 21's basis, continued from the last
    tick: :mod:`hqp_bench.limits.singularity`). ``W`` (m, n + 1): scratch."""
    m = J.shape[0]
    n = perm.shape[0]
    k = min(m, n)
    for i in range(m):
        for j in range(n):
            W[i, j] = J[i, perm[j]]
    taus = W[:, n]  # the reflectors' τ (k <= m of them)
    for j in range(k):
        alpha = W[j, j]
        xn = 0.0
        for i in range(j + 1, m):
            xn += W[i, j] * W[i, j]
        if xn == 0.0:
            taus[j] = 0.0
            continue
        beta = -math.copysign(math.sqrt(alpha * alpha + xn), alpha)
        taus[j] = (beta - alpha) / beta
        scale = 1.0 / (alpha - beta)
        for i in range(j + 1, m):
            W[i, j] *= scale
        W[j, j] = beta
        for c in range(j + 1, n):  # H_j = I - τ v vᵀ (v = (1, W[j+1:, j])) on the rest
            d = W[j, c]
            for i in range(j + 1, m):
                d += W[i, j] * W[i, c]
            d *= taus[j]
            W[j, c] -= d
            for i in range(j + 1, m):
                W[i, c] -= d * W[i, j]
    for i in range(m):  # Q = H_0 ... H_{k-1} applied to the identity, last reflector first
        for c in range(m):
            Q[i, c] = 1.0 if i == c else 0.0
    for j in range(k - 1, -1, -1):
        t = taus[j]
        if t == 0.0:
            continue
        for c in range(j, m):
            d = Q[j, c]
            for i in range(j + 1, m):
                d += W[i, j] * Q[i, c]
            d *= t
            Q[j, c] -= d
            for i in range(j + 1, m):
                Q[i, c] -= d * W[i, j]
    if Q_prev.shape[0] == m:
        for c in range(m):
            d = 0.0
            for i in range(m):
                d += Q[i, c] * Q_prev[i, c]
            if d < 0.0:
                for i in range(m):
                    Q[i, c] = -Q[i, c]


@njit(cache=True, _nrt=False)
def split_rows(Q, J, lower, jdqd, A, lo, hi):
    """A split task's rows (eqs. 21-22): ``A = Qᵀ J``, ``lo = hi = Qᵀ (lower - J̇q̇)`` (an
    equality task's bound, J̇q̇ moved over)."""
    m, n = J.shape
    for r in range(m):
        b = 0.0
        for i in range(m):
            b += Q[i, r] * (lower[i] - jdqd[i])
        lo[r] = b
        hi[r] = b
        for c in range(n):
            a = 0.0
            for i in range(m):
                a += Q[i, r] * J[i, c]
            A[r, c] = a
