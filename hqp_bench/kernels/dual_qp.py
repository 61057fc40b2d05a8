"""The dual active-set QP of the level QP: Goldfarb and Idnani's method (Math. Programming 27,
1983; the algorithm of quadprog), for

    min ½ yᵀ H y - gᵀ y   s.t.   lo <= C y <= hi        (H symmetric positive definite)

It starts at the unconstrained minimum ``H⁻¹ g`` and adds the most violated row, one at a
time, keeping the multipliers of the active rows non-negative (a row whose multiplier would
turn negative is dropped on the way): every step keeps the point optimal for the rows active
so far, so it ends after a finite number of steps at the optimum, or proves the rows
infeasible. It works on ``J = L⁻ᵀ Q`` and the triangular ``R`` of the active rows' normals
(``L`` the Cholesky factor of H), each added or dropped row updated by Givens rotations:
a step costs O(nv²) where the primal steps of :func:`~hqp_bench.kernels.level_qp._hinge_solve`
solve a KKT system (O((nv + k)³)) each. :func:`~hqp_bench.kernels.level_qp._hinge_solve` takes
its active set and makes the answer exact on it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hqp_bench.kernels.arena import _IC, _MC, _S, _SI, _VC, _declared, _mat, _vec
from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.dense import _cholesky, _zero

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

NOT_DEFINITE = -1  # H is not positive definite (its Cholesky factorisation breaks down)
INFEASIBLE = -2  # a violated row no step can satisfy
UNSETTLED = -3  # the steps ran out (DUAL_ITER_PER_ROW per row)
DUAL_ITER_PER_ROW = 4  # steps allowed per row and variable (each adds or drops one row)
_DEPENDENT = 1e-22  # a new row's normal within 1e-11 of the active ones' span: no primal step


@njit(cache=True, _nrt=False)
def _givens(a, b):
    """(c, s, r) with ``[c s; -s c] [a; b] = [r; 0]``."""
    if b == 0.0:
        return 1.0, 0.0, a
    r = np.hypot(a, b)
    return a / r, b / r, r


@njit(cache=True, _nrt=False)
def _inverse_cholesky(H, L, Li):
    """``L`` = the lower Cholesky factor of ``H`` and ``Li`` = ``L⁻¹`` (lower triangular);
    False when H is not (numerically) positive definite."""
    n = H.shape[0]
    if not _cholesky(H, L):
        return False
    for i in range(n):  # row i of L⁻¹ by forward substitution
        for j in range(i + 1, n):
            Li[i, j] = 0.0
        Li[i, i] = 1.0 / L[i, i]
        for j in range(i):
            t = 0.0
            for k in range(j, i):
                t -= L[i, k] * Li[k, j]
            Li[i, j] = t * Li[i, i]
    return True


@njit(cache=True, _nrt=False)
def _rotate_rows(X, i, j, c, s):
    """Rows i, j of ``X`` <- (c x_i + s x_j, -s x_i + c x_j)."""
    for a in range(X.shape[1]):
        xi = X[i, a]
        xj = X[j, a]
        X[i, a] = c * xi + s * xj
        X[j, a] = -s * xi + c * xj


@njit(cache=True, _nrt=False)
def _move_to_targets(JT, R, q, act_row, act_sign, lo, hi, lo_t, hi_t, y, u, v, r):
    """The end of :func:`_dual_active_set`: its active rows moved to their targets (scratch:
    ``v``, ``r``, nv each)."""
    nv = y.shape[0]
    moved = False
    for j in range(q):  # Rᵀ v = Δb (Rᵀ lower triangular)
        i = act_row[j]
        db = lo_t[i] - lo[i] if act_sign[j] > 0 else hi[i] - hi_t[i]
        if db != 0.0:
            moved = True
        t = db
        for k in range(j):
            t -= R[k, j] * v[k]
        v[j] = t / R[j, j]
    if not moved:
        return
    for k in range(q):
        for i in range(nv):
            y[i] += v[k] * JT[k, i]
    for j in range(q - 1, -1, -1):  # R r = v
        t = v[j]
        for k in range(j + 1, q):
            t -= R[j, k] * r[k]
        r[j] = t / R[j, j]
        u[j] += r[j]


@_declared(_MC, _VC, _MC, _VC, _VC, _VC, _VC, _S, _SI, _VC, _IC, _IC, _VC)
def _dual_active_set(H, g, C, lo, hi, lo_t, hi_t, S, SI, y, act_row, act_sign, u):
    """Goldfarb-Idnani for ``min ½ yᵀHy - gᵀy`` s.t. ``lo <= C y <= hi`` (a bound of ±1e20 or
    beyond is none). Returns the number q of active rows, or NOT_DEFINITE, INFEASIBLE or
    UNSETTLED; writes the answer to ``y`` (nv), the active rows to ``act_row[:q]`` with the
    bound each holds (``act_sign``: +1 lower, -1 upper) and their multipliers to ``u[:q]``
    (``act_row``, ``act_sign`` and ``u`` at least nv + 1 long).

    At the end the active rows are moved from ``lo``/``hi`` to the targets ``lo_t``/``hi_t``
    (the exact bounds of rows solved with relaxed ones): ``y`` by the least-H-norm step that
    does it, ``y + J₁ R⁻ᵀ Δb``, and the multipliers by ``R⁻¹ R⁻ᵀ Δb`` (from ``H J₁ = N R⁻¹``
    with N the active normals), so that ``H y - g = N u`` still holds; the caller checks the
    other rows and the multipliers' signs at the moved point.

    Scratch: L, Jᵀ, R (nv x nv each), d, z, r (nv each), C y (m); ints: the rows active (m)."""
    nv = H.shape[0]
    m = C.shape[0]
    L = _mat(S, 0, nv, nv)
    w = nv * nv
    JT = _mat(S, w, nv, nv)  # Jᵀ: row k is J's column k
    w += nv * nv
    R = _mat(S, w, nv, nv)
    w += nv * nv
    d = _vec(S, w, nv)
    w += nv
    z = _vec(S, w, nv)
    w += nv
    r = _vec(S, w, nv)
    w += nv
    cy = _vec(S, w, m)
    in_act = _vec(SI, 0, m)
    if not _inverse_cholesky(H, L, JT):  # J = L⁻ᵀ
        return NOT_DEFINITE
    _zero(y)
    for k in range(nv):  # y = J Jᵀ g
        t = 0.0
        for i in range(nv):
            t += JT[k, i] * g[i]
        for i in range(nv):
            y[i] += t * JT[k, i]
    for i in range(nv):
        for j in range(nv):
            R[i, j] = 0.0
    for i in range(m):
        in_act[i] = 0
    q = 0
    for _ in range(DUAL_ITER_PER_ROW * (m + nv) + 10):
        # the most violated row not active
        best = 0.0
        p = -1
        sp = 0
        for i in range(m):
            t = 0.0
            for k in range(nv):
                t += C[i, k] * y[k]
            cy[i] = t
            if in_act[i]:
                continue
            tol = 1e-12 * (1.0 + abs(t))
            if lo[i] > -1e20 and lo[i] - t > tol and lo[i] - t > best:
                best = lo[i] - t
                p = i
                sp = 1
            if hi[i] < 1e20 and t - hi[i] > tol and t - hi[i] > best:
                best = t - hi[i]
                p = i
                sp = -1
        if p < 0:
            _move_to_targets(JT, R, q, act_row, act_sign, lo, hi, lo_t, hi_t, y, u, d, r)
            return q
        bound = lo[p] if sp > 0 else -hi[p]
        up = 0.0  # its multiplier so far
        while True:
            dd = 0.0
            for k in range(nv):  # d = Jᵀ n, n = sp C[p]
                t = 0.0
                for i in range(nv):
                    t += JT[k, i] * C[p, i]
                d[k] = sp * t
                dd += d[k] * d[k]
            _zero(z)
            zn = 0.0
            for k in range(q, nv):  # z = J₂ d₂, the primal step direction
                zn += d[k] * d[k]
                for i in range(nv):
                    z[i] += d[k] * JT[k, i]
            for i in range(q - 1, -1, -1):  # r = R⁻¹ d₁, the multipliers' change
                t = d[i]
                for k in range(i + 1, q):
                    t -= R[i, k] * r[k]
                r[i] = t / R[i, i]
            t1 = np.inf  # the dual (partial) step: an active multiplier reaches zero
            kk = -1
            for j in range(q):
                if r[j] > 0.0 and u[j] / r[j] < t1:
                    t1 = u[j] / r[j]
                    kk = j
            t2 = np.inf  # the full step: row p holds
            if zn > _DEPENDENT * dd:
                ny = 0.0
                for k in range(nv):
                    ny += C[p, k] * y[k]
                t2 = -(sp * ny - bound) / zn
            step = min(t1, t2)
            if not np.isfinite(step):
                return INFEASIBLE
            if np.isfinite(t2):
                for i in range(nv):
                    y[i] += step * z[i]
            for j in range(q):
                u[j] -= step * r[j]
            up += step
            if step == t2:  # add row p: rotate d[q+1:] to zero, into J's columns
                for i in range(nv - 1, q, -1):
                    if d[i] == 0.0:
                        continue
                    c, s, rr = _givens(d[i - 1], d[i])
                    d[i - 1] = rr
                    d[i] = 0.0
                    _rotate_rows(JT, i - 1, i, c, s)
                for i in range(q + 1):
                    R[i, q] = d[i]
                act_row[q] = p
                act_sign[q] = sp
                u[q] = up
                in_act[p] = 1
                q += 1
                break
            # drop the active row kk, restore R's triangle, and try row p again
            in_act[act_row[kk]] = 0
            for j in range(kk, q - 1):
                for i in range(nv):
                    R[i, j] = R[i, j + 1]
                act_row[j] = act_row[j + 1]
                act_sign[j] = act_sign[j + 1]
                u[j] = u[j + 1]
            for i in range(nv):
                R[i, q - 1] = 0.0
            q -= 1
            for j in range(kk, q):
                c, s, rr = _givens(R[j, j], R[j + 1, j])
                for a in range(j, q):
                    rj = R[j, a]
                    rj1 = R[j + 1, a]
                    R[j, a] = c * rj + s * rj1
                    R[j + 1, a] = -s * rj + c * rj1
                _rotate_rows(JT, j, j + 1, c, s)
    return UNSETTLED


