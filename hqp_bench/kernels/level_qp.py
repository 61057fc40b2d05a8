"""The level QP of the cascade kernel and its null-space updates.

:func:`_level_qp` solves one level that the closed form cannot (inequality rows, or an
equality level whose closed form breaks an inherited row): ``min ||A Z y - b||`` plus the
squared distances of its inequality rows to their bounds, over ``y`` subject to the inherited
rows: first by the exact primal active-set step of :func:`_polish` (KKT-checked), as the
reference core's :meth:`~hqp_bench.qp.level_qp.LevelQP._polish` does; when that does not
settle (the large hierarchies of ``bench --scaling``), and at once for a level with no
inequality rows of its own (only inherited ones), by :func:`_hinge_solve`, the active set
from the dual active-set method of :mod:`.dual_qp` and then exact KKT-checked steps, where the
reference core hands the level to a QP backend. What neither settles it reports, and the
caller hands that cascade to the reference core. :func:`_null_update` narrows the null-space
basis by the rows a level pins.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

# CALLED_AT: build's compile listener reads it from the module of a helper called by address
from hqp_bench.kernels.arena import (CALLED_AT, _B, _F, _I, _IC, _M, _MC, _S, _SI, _V, _VC,  # noqa: F401
                                     _called_at, _declared, _mat, _rest, _vec)
from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.dense import (_copy, _copy2, _damping_square, _eye, _ifill,
                                     _jacobi_sigma, _lstsq, _lu_solve, _min_norm_factor_at, _mm,
                                     _mtm, _mtv, _mv, _null_apply, _zero, _zero2)
from hqp_bench.kernels.dual_qp import _dual_active_set

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

_BIG = 1e20
_POLISH_ITER = 25  # exact steps of _polish and _hinge_solve (HierarchicalQP._polish's max_iter)
_SIDE_ROUNDS = 20  # dual active-set solves of _hinge_solve, one per change of the own sides

@njit(cache=True, _nrt=False)
def _initial_active(gv, lo_r, hi_r, cold, at_lo, at_hi):
    """The rows of ``G v`` (``gv``) at their lower or upper bound (within 1e-5 relative) into
    ``at_lo`` / ``at_hi`` as 0/1; from a ``cold`` start with more than one, only the most
    violated of them. Returns that row (the one the first step may not drop), or -1."""
    mg = gv.shape[0]
    n_act = 0
    for i in range(mg):
        tol = 1e-5 * (1.0 + abs(gv[i]))
        at_lo[i] = 1 if gv[i] - lo_r[i] <= tol else 0
        at_hi[i] = 1 if (hi_r[i] - gv[i] <= tol) and at_lo[i] == 0 else 0
        if at_lo[i] or at_hi[i]:
            n_act += 1
    last = -1
    if cold and n_act > 1:
        best = -np.inf
        for i in range(mg):
            if at_lo[i] or at_hi[i]:
                d = max(lo_r[i] - gv[i], gv[i] - hi_r[i])
                if last < 0 or d > best:
                    best = d
                    last = i
        keep_lo, keep_hi = at_lo[last], at_hi[last]
        _ifill(at_lo, 0)
        _ifill(at_hi, 0)
        at_lo[last] = keep_lo
        at_hi[last] = keep_hi
    return last


@njit(cache=True, _nrt=False)
def _most_violated(gn, lo_r, hi_r):
    """(by how much, which) of the rows ``gn`` most beyond its bounds (within 1e-9 relative;
    ``-inf, -1`` when there are none)."""
    vmax = -np.inf
    vi = -1
    for i in range(gn.shape[0]):
        ftol = 1e-9 * (1.0 + abs(gn[i]))
        d = max(lo_r[i] - ftol - gn[i], gn[i] - hi_r[i] - ftol)
        if d > vmax or vi < 0:
            vmax = d
            vi = i
    return vmax, vi


@njit(cache=True, _nrt=False)
def _working_set(at_lo, at_hi, idx):
    """The rows held at a bound (``at_lo`` or ``at_hi``) into ``idx``; returns how many."""
    k = 0
    for i in range(at_lo.shape[0]):
        if at_lo[i] or at_hi[i]:
            idx[k] = i
            k += 1
    return k


@njit(cache=True, _nrt=False)
def _kkt_solve(K, rhs, a_lu, sol, limit, S):
    """``sol`` = the solution of ``K sol = rhs`` by Gaussian elimination (in the copy
    ``a_lu``); the minimum-norm least squares instead when K is singular or the answer is not
    finite or beyond ``limit`` (scratch ``S``: the least squares')."""
    ok = _lu_solve(K, rhs, a_lu, sol)
    if ok:
        big = 0.0
        fin = True
        for i in range(sol.shape[0]):
            if not np.isfinite(sol[i]):
                fin = False
            elif abs(sol[i]) > big:
                big = abs(sol[i])
        ok = fin and big <= limit
    if not ok:
        _lstsq(K, rhs, 2.220446049250313e-16 * K.shape[0], S, sol)


@njit(cache=True, _nrt=False)
def _inconsistent_row(R, idx, k, at_lo, lo, hi, x, feas_tol, last):
    """When a working row of ``R`` (``idx[:k]``, held at ``lo`` or ``hi``) misses its target at
    ``x`` beyond ``feas_tol`` (dependent, inconsistent rows), the one that misses most but the
    newest (``last``), to drop; else -1."""
    worst_res = -2.0
    worst = -1
    bad = False
    for a in range(k):
        i = idx[a]
        t = lo[i] if at_lo[i] else hi[i]
        gx = 0.0
        for j in range(x.shape[0]):
            gx += R[i, j] * x[j]
        res = abs(gx - t)
        if res > feas_tol * (1.0 + abs(t)):
            bad = True
        if i == last:
            res = -1.0
        if res > worst_res:
            worst_res = res
            worst = i
    return worst if bad else -1


@njit(cache=True, _nrt=False)
def _hold_most_violated(gv, lo_r, hi_r, at_lo, at_hi):
    """The row of ``gv`` most beyond its bounds (:func:`_most_violated`) held at that bound;
    returns it, or -1 when no row is beyond."""
    vmax, vi = _most_violated(gv, lo_r, hi_r)
    if gv.shape[0] == 0 or not vmax > 0:
        return -1
    if gv[vi] < lo_r[vi]:
        at_lo[vi] = 1
    else:
        at_hi[vi] = 1
    return vi


@njit(cache=True, _nrt=False)
def _wrong_multiplier(sol, first, idx, k, at_lo):
    """(how wrong, which) the worst multiplier of the working set is: the KKT solution's
    ``mu = sol[first:first + k]`` gives ``λ = -mu``; a row held at its lower bound needs
    ``λ >= 0``, at its upper one ``λ <= 0``."""
    wmax = -np.inf
    wi = -1
    for a in range(k):
        i = idx[a]
        lam = -sol[first + a]
        wv = -lam if at_lo[i] else lam
        if wv > wmax or wi < 0:
            wmax = wv
            wi = i
    return wmax, wi


@njit(cache=True, _nrt=False)
def _strong_rows(sol, first, idx, k, threshold, strong):
    """The working rows whose multiplier exceeds ``threshold`` in size, as 1 in ``strong``."""
    for a in range(k):
        if abs(sol[first + a]) > threshold:
            strong[idx[a]] = 1


@_declared(_MC, _VC, _MC, _VC, _VC, _VC, _VC, _VC, _B, _F, _S, _SI, _VC, _IC)
def _polish(E, e, G, lo, hi, lo_r, hi_r, v, cold, feas_tol, S, SI, v_out, strong):
    """Exact ``min ||E v - e||`` s.t. ``lo <= G v <= hi`` by primal active-set steps from ``v``
    (HierarchicalQP._polish). Returns settled; the solution goes to ``v_out`` (nv,), the
    strong rows (a multiplier well above zero) to ``strong`` (mg,) as 0/1.

    Scratch: EᵀE (nv x nv), Eᵀe (nv), G v before and after the step (mg each), the KKT
    matrix and right-hand side (at most nk = nv + mg square), their LU copies, the solution
    (nk), the least squares' scratch; ints: the bounds held at lower and at
    upper, the active row indices (mg each)."""
    nv = E.shape[1]
    mg = G.shape[0]
    nk = nv + mg
    EtE = _mat(S, 0, nv, nv)
    w = nv * nv
    Ete = _vec(S, w, nv)
    w += nv
    gv = _vec(S, w, mg)
    w += mg
    gn = _vec(S, w, mg)
    w += mg
    wK = w
    w += nk * nk
    wr = w
    w += nk
    wa = w
    w += nk * nk
    wb = w
    w += nk
    at_lo = _vec(SI, 0, mg)
    at_hi = _vec(SI, mg, mg)
    idx = _vec(SI, 2 * mg, mg)
    _mtm(E, EtE)
    _mtv(E, e, Ete)
    tr = 0.0
    for i in range(nv):
        tr += EtE[i, i]
    delta = 1e-12 * max(1.0, tr / max(nv, 1))
    for i in range(nv):
        EtE[i, i] += delta
    _mv(G, v, gv)
    last = _initial_active(gv, lo_r, hi_r, cold, at_lo, at_hi)
    scale = 1.0
    amax = 0.0
    for i in range(nv):
        if abs(Ete[i]) > amax:
            amax = abs(Ete[i])
    scale += amax
    _ifill(strong, 0)
    for _ in range(_POLISH_ITER):
        k = _working_set(at_lo, at_hi, idx)
        nkk = nv + k
        K = _mat(S, wK, nkk, nkk)
        rhs = _vec(S, wr, nkk)
        _zero2(K)
        _zero(rhs)
        _copy2(K[:nv, :nv], EtE)
        _copy(rhs[:nv], Ete)
        for a in range(k):
            i = idx[a]
            for j in range(nv):
                K[nv + a, j] = G[i, j]
                K[j, nv + a] = G[i, j]
            rhs[nv + a] = lo[i] if at_lo[i] else hi[i]
        sol = _vec(S, wb, nkk)
        _kkt_solve(K, rhs, _mat(S, wa, nkk, nkk), sol, 1e12 * scale, _rest(S, w))
        v_new = sol[:nv]
        worst = _inconsistent_row(G, idx, k, at_lo, lo, hi, v_new, feas_tol, last)
        if worst >= 0:
            at_lo[worst] = 0
            at_hi[worst] = 0
            continue
        _mv(G, v_new, gn)
        vi = _hold_most_violated(gn, lo_r, hi_r, at_lo, at_hi)
        if vi >= 0:
            last = vi
            continue
        if not k:
            _copy(v_out, v_new)
            return True
        ltol = 1e-9 * scale
        wmax, wi = _wrong_multiplier(sol, nv, idx, k, at_lo)
        if wmax <= ltol:
            _strong_rows(sol, nv, idx, k, 1e3 * ltol, strong)
            _copy(v_out, v_new)
            return True
        at_lo[wi] = 0
        at_hi[wi] = 0
    _copy(v_out, v)
    return False


@njit(cache=True, _nrt=False)
def _penalised(H0, g0, A, lo_o, hi_o, side, delta, H, g):
    """The level's quadratic with the own rows of ``side`` (-1: below their lower bound, +1:
    above their upper one, 0: within) as squared residuals towards that bound: ``H = H0 +
    (1 + δ) Σ a_iᵀ a_i + δ I``, ``g = g0 + (1 + δ) Σ a_iᵀ t_i`` (the slack's own proximal term
    δ s² of the formulation in (y, s), kept so that both give the same optimum even along a
    direction the objective leaves flat to O(δ))."""
    p = H0.shape[0]
    _copy2(H, H0)
    _copy(g, g0)
    w = 1.0 + delta
    for a in range(A.shape[0]):
        if side[a] == 0:
            continue
        t = lo_o[a] if side[a] < 0 else hi_o[a]
        for i in range(p):
            ai = w * A[a, i]
            if ai == 0.0:
                continue
            g[i] += ai * t
            for j in range(p):
                H[i, j] += ai * A[a, j]
    for i in range(p):
        H[i, i] += delta


@njit(cache=True, _nrt=False)
def _new_sides(ay, lo_o, hi_o, side):
    """The own rows' sides at the point where they take the values ``ay``: a penalised row
    that is back within its bound (its slack would change sign) leaves, a row beyond a bound
    enters (within 1e-9 relative either way). Returns whether any side changed."""
    changed = False
    for a in range(ay.shape[0]):
        ftol = 1e-9 * (1.0 + abs(ay[a]))
        s = side[a]
        if s < 0 and ay[a] > lo_o[a] + ftol:
            s = 0
        elif s > 0 and ay[a] < hi_o[a] - ftol:
            s = 0
        if s == 0:
            if ay[a] < lo_o[a] - ftol:
                s = -1
            elif ay[a] > hi_o[a] + ftol:
                s = 1
        if s != side[a]:
            side[a] = s
            changed = True
    return changed


@njit(cache=True, _nrt=False)
def _stationary(H, g, CZ, y, q, act_row, act_sign, u, ltol, r):
    """Whether ``H y - g`` is the active rows' normals times their multipliers (within
    ``ltol`` in every component): the KKT condition the dual active set's point must meet to
    be taken as the level's answer (scratch ``r``, p)."""
    p = y.shape[0]
    for i in range(p):
        t = -g[i]
        for j in range(p):
            t += H[i, j] * y[j]
        r[i] = t
    for j in range(q):
        c = u[j] * act_sign[j]
        row = act_row[j]
        for i in range(p):
            r[i] -= c * CZ[row, i]
    for i in range(p):
        if abs(r[i]) > ltol:
            return False
    return True


@njit(cache=True, _nrt=False)
def _own_strong(ay, lo_o, hi_o, side, ltol, strong_own):
    """The own rows whose slack (a penalised row's residual towards its bound) is non-zero."""
    for a in range(ay.shape[0]):
        if side[a] != 0:
            t = lo_o[a] if side[a] < 0 else hi_o[a]
            if abs(t - ay[a]) > 1e3 * ltol:
                strong_own[a] = 1


@_declared(_MC, _VC, _MC, _VC, _VC, _MC, _VC, _VC, _VC, _VC, _VC, _F, _S, _SI, _VC, _IC, _IC)
def _hinge_solve(E0, e0, A, lo_o, hi_o, CZ, lo_x, hi_x, lo_r, hi_r, y0, feas_tol, S, SI, y_out,
                 strong_own, strong_inh):
    """The level QP in ``y`` alone:

        min ||E0 y - e0||² + Σ_i dist(a_i y, [lo_o_i, hi_o_i])² + δ ||y||²
        s.t. lo <= CZ y <= hi                                   (the inherited rows)

    the slack ``s_i`` of an own row ``a_i`` eliminated (at the optimum it is the distance of
    ``a_i y`` to its interval, so the objective is the same as over ``(y, s)``). The own rows
    beyond their bounds (their "sides") and the inherited rows at a bound (the working set)
    are found first by the dual active set (:func:`~hqp_bench.kernels.dual_qp._dual_active_set`)
    on the quadratic of the sides so far, the sides then updated at its answer, until they
    stay; its answer is the level's when no own row is penalised and it meets the KKT
    conditions. Otherwise exact steps go on from there (each a KKT solve of the augmented
    system: the point, the penalised rows' residuals and the multipliers) that add the most
    violated inherited row, change the sides or drop a row whose multiplier has the wrong
    sign, until the KKT conditions hold (usually at once). Returns settled; writes y (p) to
    ``y_out``, the strong own rows (slack non-zero) to ``strong_own`` (mi) and the strong
    inherited rows (multiplier non-zero) to ``strong_inh`` (mc), as 0/1.

    Scratch: E0ᵀE0, H (p x p each), E0ᵀe0, g (p each), A y (mi), CZ y (mc), the KKT matrix and
    its LU copy ((p + mi + mc)² each), its right-hand side and solution (p + mi + mc each), the
    dual answer (p), multipliers (p + 1) and stationarity residual (p), then the dual's or the
    least squares' scratch; ints: the sides (mi), the bounds held at lower and upper, the working
    set's indices (mc each), the dual's active rows and their bounds (p + 1 each), the
    penalised rows' indices (mi)."""
    p = E0.shape[1]
    mi = A.shape[0]
    mc = CZ.shape[0]
    nk = p + mi + mc
    H0 = _mat(S, 0, p, p)
    w = p * p
    H = _mat(S, w, p, p)
    w += p * p
    g0 = _vec(S, w, p)
    w += p
    g = _vec(S, w, p)
    w += p
    ay = _vec(S, w, mi)
    w += mi
    cy = _vec(S, w, mc)
    w += mc
    wK = w
    w += nk * nk
    wa = w
    w += nk * nk
    wr = w
    w += nk
    wb = w
    w += nk
    yd = _vec(S, w, p)
    w += p
    ud = _vec(S, w, p + 1)
    w += p + 1
    kkt_res = _vec(S, w, p)
    w += p
    side = _vec(SI, 0, mi)
    at_lo = _vec(SI, mi, mc)
    at_hi = _vec(SI, mi + mc, mc)
    idx = _vec(SI, mi + 2 * mc, mc)
    act_row = _vec(SI, mi + 3 * mc, p + 1)
    act_sign = _vec(SI, mi + 3 * mc + p + 1, p + 1)
    idx_p = _vec(SI, mi + 3 * mc + 2 * (p + 1), mi)
    wi = 2 * mi + 3 * mc + 2 * (p + 1)
    _mtm(E0, H0)
    _mtv(E0, e0, g0)
    tr = 0.0
    for i in range(p):
        tr += H0[i, i]
    delta = 1e-12 * max(1.0, (tr + mi) / max(p + mi, 1))
    amax = 0.0
    for i in range(p):
        if abs(g0[i]) > amax:
            amax = abs(g0[i])
    ltol = 1e-9 * (1.0 + amax)
    _mv(A, y0, ay)
    for a in range(mi):
        side[a] = -1 if ay[a] < lo_o[a] else (1 if ay[a] > hi_o[a] else 0)
    _ifill(at_lo, 0)
    _ifill(at_hi, 0)
    _ifill(strong_own, 0)
    _ifill(strong_inh, 0)
    if mc:
        for _ in range(_SIDE_ROUNDS):
            _penalised(H0, g0, A, lo_o, hi_o, side, delta, H, g)
            q = _dual_active_set(H, g, CZ, lo_r, hi_r, lo_x, hi_x, _rest(S, w), _rest(SI, wi),
                                 yd, act_row, act_sign, ud)
            if q < 0:
                break  # the exact steps alone, from no inherited row active
            _mv(A, yd, ay)
            if _new_sides(ay, lo_o, hi_o, side):
                continue
            for j in range(q):
                if act_sign[j] > 0:
                    at_lo[act_row[j]] = 1
                else:
                    at_hi[act_row[j]] = 1
            # its answer, moved to the exact bounds, is the level's when it is still feasible
            # and the multipliers keep their signs; else the exact steps go on from its rows
            _mv(CZ, yd, cy)
            vmax, _vi = _most_violated(cy, lo_r, hi_r)
            umin = 0.0
            for j in range(q):
                umin = min(umin, ud[j])
            n_pen = 0
            for a in range(mi):
                n_pen += side[a] != 0
            # (with penalised rows its H holds their normal equations, the square of their
            # condition: the exact steps answer then, from the augmented system)
            if n_pen == 0 and vmax <= 0.0 and umin >= -ltol and _stationary(H, g, CZ, yd, q, act_row, act_sign,
                                                             ud, ltol, kkt_res):
                for j in range(q):
                    if ud[j] > 1e3 * ltol:
                        strong_inh[act_row[j]] = 1
                _own_strong(ay, lo_o, hi_o, side, ltol, strong_own)
                _copy(y_out, yd)
                return True
            break
    last = -1  # the inherited row added last: an inconsistency drops another one
    for i in range(p):
        H0[i, i] += delta
    for _ in range(_POLISH_ITER):
        # the augmented system of the penalised rows (their weighted residuals r_i = (1 + δ)
        # (a_i y - t_i) as unknowns, so their condition is not squared) and the working set:
        # [H0 + δI, A_Pᵀ, C_Wᵀ; A_P, -I/(1 + δ), 0; C_W, 0, 0] [y; r; mu] = [g0; t_P; t_W]
        n_pen = 0
        for a in range(mi):
            if side[a] != 0:
                idx_p[n_pen] = a
                n_pen += 1
        k = _working_set(at_lo, at_hi, idx)
        o = p + n_pen
        nkk = o + k
        K = _mat(S, wK, nkk, nkk)
        rhs = _vec(S, wr, nkk)
        _zero2(K)
        _copy2(K[:p, :p], H0)
        _copy(rhs[:p], g0)
        for b in range(n_pen):
            a = idx_p[b]
            for j in range(p):
                K[p + b, j] = A[a, j]
                K[j, p + b] = A[a, j]
            K[p + b, p + b] = -1.0 / (1.0 + delta)  # r = (1 + δ)(a y - t): see _penalised
            rhs[p + b] = lo_o[a] if side[a] < 0 else hi_o[a]
        for b in range(k):
            i = idx[b]
            for j in range(p):
                K[o + b, j] = CZ[i, j]
                K[j, o + b] = CZ[i, j]
            rhs[o + b] = lo_x[i] if at_lo[i] else hi_x[i]
        sol = _vec(S, wb, nkk)
        _kkt_solve(K, rhs, _mat(S, wa, nkk, nkk), sol, 1e12 * (1.0 + amax), _rest(S, w))
        y = sol[:p]
        worst = _inconsistent_row(CZ, idx, k, at_lo, lo_x, hi_x, y, feas_tol, last)
        if worst >= 0:  # dependent, inconsistent working rows: drop the worst but the newest
            at_lo[worst] = 0
            at_hi[worst] = 0
            continue
        _mv(A, y, ay)
        if _new_sides(ay, lo_o, hi_o, side):
            continue
        _mv(CZ, y, cy)
        vi = _hold_most_violated(cy, lo_r, hi_r, at_lo, at_hi)
        if vi >= 0:
            last = vi
            continue
        # stationarity: H y - g + CWᵀ mu = 0 (see _wrong_multiplier)
        wmax, wv_i = _wrong_multiplier(sol, o, idx, k, at_lo)
        if k == 0 or wmax <= ltol:
            _strong_rows(sol, o, idx, k, 1e3 * ltol, strong_inh)
            _own_strong(ay, lo_o, hi_o, side, ltol, strong_own)
            _copy(y_out, y)
            return True
        at_lo[wv_i] = 0
        at_hi[wv_i] = 0
    return False


@njit(cache=True, _nrt=False)
def _reached_rows(CZ, reach):
    """The inherited rows (rows of ``CZ`` = ``C Z``) that a free direction reaches (an entry
    above 1e-12), their indices into ``reach``; returns how many."""
    m_c = 0
    for i in range(CZ.shape[0]):
        big = 0.0
        for j in range(CZ.shape[1]):
            if abs(CZ[i, j]) > big:
                big = abs(CZ[i, j])
        if big > 1e-12:
            reach[m_c] = i
            m_c += 1
    return m_c


@njit(cache=True, _nrt=False)
def _level_residual(Ae, be, Zp, x_p, Be, re):
    """A level's rows in the free directions, ``Be = Ae Z``, and what they still miss at
    ``x_p``, ``re = be - Ae x_p``."""
    _mm(Ae, Zp, Be)
    _mv(Ae, x_p, re)
    for a in range(Ae.shape[0]):
        re[a] = be[a] - re[a]


@njit(cache=True, _nrt=False)
def _damping_rows(E, first, V, lam):
    """The damping rows ``sqrt(λ_j) v_jᵀ`` of the directions with ``λ_j > 0`` into ``E`` from
    row ``first`` (columns 0..p-1, ``V`` p x p)."""
    d = first
    for j in range(V.shape[1]):
        if lam[j] > 0.0:
            rt = np.sqrt(lam[j])
            for i in range(V.shape[0]):
                E[d, i] = rt * V[i, j]
            d += 1


@njit(cache=True, _nrt=False)
def _damping_of(Be, W, V, sig, lam, rank_tol, damping, band):
    """The damping of ``Be`` = ``Ae Z`` (:mod:`hqp_bench.qp.damping`): its Jacobi SVD (``W`` =
    U Σ, ``V``), the singular values into ``sig`` and each direction's ``λ²`` into ``lam`` (0:
    not damped). Returns (the damped directions, the largest fraction of a step withheld)."""
    p = Be.shape[1]
    smax = _jacobi_sigma(Be, W, V, sig)
    tol = rank_tol * max(1.0, smax)
    nd = 0
    part = 0.0
    for j in range(p):
        lam[j] = 0.0
        if sig[j] > tol:
            lam[j] = _damping_square(sig[j], smax, damping, band)
            if lam[j] > 0.0:
                part = max(part, lam[j] / (sig[j] * sig[j] + lam[j]))
                nd += 1
    return nd, part


@_declared(_VC, _MC, _I, _MC, _VC, _MC, _VC, _VC, _MC, _VC, _VC, _I, _VC, _B, _B, _F, _F, _F, _F, _F,
           _S, _SI, _VC, _IC, _IC)
def _level_qp_hinge(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess, has_guess,
                    min_norm, feas_tol, relax_tol, rank_tol, damping, band, S, SI, y_out, own,
                    inh):
    """One level as a QP in ``y``, the slacks of its inequality rows eliminated, by
    :func:`_hinge_solve` (what :func:`_level_qp` does when its exact steps do not settle); ``damping`` (``Λ²``) > 0 adds the
    damping rows ``λ_i v_iᵀ y`` of the SVD of ``Ae Z`` to the objective
    (:mod:`hqp_bench.qp.damping`). Returns (settled, m_c, the fraction of a step the damping
    withholds) and writes y (p,) to ``y_out``, the strong rows of the level's Ai to ``own``
    (mi,) as 0/1, the strong inherited row indices into C (−1 for the others) to ``inh[:m_c]``
    (``inh`` at least mc long), m_c the inherited rows a free direction reaches.

    Scratch: C Z (mc x p), the reached rows' C Z (m_c x p) with their exact and relaxed bounds
    (m_c each), Ai Z (mi x p) with its bounds (mi each), the objective E0, e0 (at most (me + p)
    x p), Ae x_p's residual (me), the SVD of Ae Z when damped (me x p, p x p, p), then
    :func:`_hinge_solve`'s; ints: the reached rows (mc), the strong flags (mi + m_c)."""
    n = x_p.shape[0]
    mi = Ai.shape[0]
    Zp = Z[:, :p]
    # inherited rows that a free direction reaches
    CZall = _mat(S, 0, mc, p)
    w = mc * p
    _mm(C[:mc], Zp, CZall)
    reach = _vec(SI, 0, mc)
    wi = mc
    m_c = _reached_rows(CZall, reach)
    CZ = _mat(S, w, m_c, p)
    w += m_c * p
    lo_x = _vec(S, w, m_c)
    w += m_c
    hi_x = _vec(S, w, m_c)
    w += m_c
    lo_r = _vec(S, w, m_c)
    w += m_c
    hi_r = _vec(S, w, m_c)
    w += m_c
    for b in range(m_c):
        i = reach[b]
        cx = 0.0
        for j in range(n):
            cx += C[i, j] * x_p[j]
        # relaxed by the feasibility tolerance: a higher level's optimum often sits on a
        # vertex of these rows, and rounding must not make the remaining interval empty
        s = relax_tol * (1.0 + abs(cx))
        for j in range(p):
            CZ[b, j] = CZall[i, j]
        lo_r[b] = min(max(c_lo[i] - cx - s, -_BIG), _BIG)
        hi_r[b] = min(max(c_hi[i] - cx + s, -_BIG), _BIG)
        lo_x[b] = lo_r[b] + s
        hi_x[b] = hi_r[b] - s
    AiZ = _mat(S, w, mi, p)
    w += mi * p
    lo_o = _vec(S, w, mi)
    w += mi
    hi_o = _vec(S, w, mi)
    w += mi
    if mi:
        _mm(Ai, Zp, AiZ)
        _mv(Ai, x_p, lo_o)
        for a in range(mi):
            ax = lo_o[a]
            lo_o[a] = min(max(li[a] - ax, -_BIG), _BIG)
            hi_o[a] = min(max(ui[a] - ax, -_BIG), _BIG)
    part = 0.0
    if min_norm:
        E = _mat(S, w, p, p)
        w += p * p
        e = _vec(S, w, p)
        w += p
        _eye(E)
        _zero(e)
    else:
        me = Ae.shape[0]
        Be = _mat(S, w, me, p)
        w += me * p
        re = _vec(S, w, me)
        w += me
        _level_residual(Ae, be, Zp, x_p, Be, re)
        nd = 0  # damped directions
        dm = me if damping > 0.0 else 0  # the SVD's scratch, when damped
        dp = p if damping > 0.0 else 0
        W = _mat(S, w, dm, dp)
        w += dm * dp
        V = _mat(S, w, dp, dp)
        w += dp * dp
        sig = _vec(S, w, dp)
        w += dp
        lam = _vec(S, w, dp)
        w += dp
        if damping > 0.0 and me > 0:
            nd, part = _damping_of(Be, W, V, sig, lam, rank_tol, damping, band)
        E = _mat(S, w, me + nd, p)
        w += (me + nd) * p
        e = _vec(S, w, me + nd)
        w += me + nd
        _zero2(E)
        _zero(e)
        _copy2(E[:me], Be)
        _copy(e[:me], re)
        if nd:
            _damping_rows(E, me, V, lam)
    y0 = _vec(S, w, p)
    w += p
    _zero(y0)
    if has_guess:
        _copy(y0, y_guess)
    strong_inh = _vec(SI, wi, m_c)
    wi += m_c
    settled = _hinge_solve(E, e, AiZ, lo_o, hi_o, CZ, lo_x, hi_x, lo_r, hi_r, y0, feas_tol,
                           _rest(S, w), _rest(SI, wi), y_out, own, strong_inh)
    for b in range(m_c):
        inh[b] = reach[b] if strong_inh[b] else -1
    return settled, m_c, part


@_called_at(types.Tuple((_B, _I, _F)), _VC, _MC, _I, _MC, _VC, _MC, _VC, _VC, _MC, _VC, _VC, _I,
            _VC, _B, _B, _F, _F, _F, _F, _F, _S, _SI, _VC, _IC, _IC)
def _level_qp(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess, has_guess,
              min_norm, feas_tol, relax_tol, rank_tol, damping, band, S, SI, y_out, own, inh):
    """One level as a QP in ``v = (y, s)`` (HierarchicalQP._solve_level_qp), by the exact
    active-set step; when that does not settle, or at once when the level has no inequality
    rows (``mi = 0``), by :func:`_level_qp_hinge` (the dual active set) instead of the
    reference core; ``damping`` (``Λ²``) > 0 adds the damping rows ``λ_i v_iᵀ y`` of the SVD
    of ``Ae Z`` to the objective (:mod:`hqp_bench.qp.damping`). Returns (settled, m_c, the
    fraction of a step the damping withholds) and writes y (p,) to ``y_out``, the strong rows of
    the level's Ai to ``own`` (mi,) as 0/1, the strong inherited row indices into C (−1 for
    the others) to ``inh[:m_c]`` (``inh`` at least mc long), m_c the inherited rows a free
    direction reaches.

    Scratch: C Z (mc x p), the constraint matrix G (mg x nv) with its bounds, slacks and
    relaxed bounds (mg each), Ai Z (mi x p), Ai x_p (mi), the objective E, e (at most
    (me + mi + p) x nv), Ae Z, Ae x_p and its residual (me), the SVD of Ae Z when damped
    (me x p, p x p, p), the start and the answer (nv each), then :func:`_polish`'s; ints: the
    reached rows (mc) and the strong flags (mg)."""
    n = x_p.shape[0]
    mi = Ai.shape[0]
    if mi == 0:
        # no slacks: both methods solve the same strictly convex QP in y, and the dual active
        # set settles where the primal steps cycle (and costs O(p²) a row, not a KKT solve).
        # With slacks the primal steps come first: where the level is flat to O(δ) in some
        # direction, two exact methods end on points far apart within their tolerances (an
        # n = 7 case of tests/kernels/test_core.py: 177 apart, the same slacks), and the
        # reference core takes the primal steps
        return _level_qp_hinge(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess,
                               has_guess, min_norm, feas_tol, relax_tol, rank_tol, damping,
                               band, S, SI, y_out, own, inh)
    Zp = Z[:, :p]
    # inherited rows that a free direction reaches
    CZall = _mat(S, 0, mc, p)
    w = mc * p
    _mm(C[:mc], Zp, CZall)
    reach = _vec(SI, 0, mc)
    wi = mc
    m_c = _reached_rows(CZall, reach)
    mg = mi + m_c
    nv = p + mi
    G = _mat(S, w, mg, nv)
    w += mg * nv
    _zero2(G)
    lo_all = _vec(S, w, mg)
    w += mg
    hi_all = _vec(S, w, mg)
    w += mg
    slack = _vec(S, w, mg)
    w += mg
    _zero(slack)
    if mi:
        AiZ = _mat(S, w, mi, p)
        ax = _vec(S, w + mi * p, mi)
        _mm(Ai, Zp, AiZ)
        _mv(Ai, x_p, ax)
        for a in range(mi):
            for j in range(p):
                G[a, j] = AiZ[a, j]
            G[a, p + a] = 1.0
            lo_all[a] = li[a] - ax[a]
            hi_all[a] = ui[a] - ax[a]
        w += mi * p + mi
    for b in range(m_c):
        i = reach[b]
        cx = 0.0
        for j in range(n):
            cx += C[i, j] * x_p[j]
        s = relax_tol * (1.0 + abs(cx))
        slack[mi + b] = s
        for j in range(p):
            G[mi + b, j] = CZall[i, j]
        lo_all[mi + b] = c_lo[i] - cx - s
        hi_all[mi + b] = c_hi[i] - cx + s
    for a in range(mg):
        lo_all[a] = min(max(lo_all[a], -_BIG), _BIG)
        hi_all[a] = min(max(hi_all[a], -_BIG), _BIG)
    lo_x = _vec(S, w, mg)
    w += mg
    hi_x = _vec(S, w, mg)
    w += mg
    _copy(lo_x, lo_all)
    _copy(hi_x, hi_all)
    for a in range(mi, mg):
        lo_x[a] += slack[a]
        hi_x[a] -= slack[a]
    part = 0.0
    if min_norm:
        E = _mat(S, w, p, p)
        w += p * p
        e = _vec(S, w, p)
        w += p
        _eye(E)
        _zero(e)
    else:
        me = Ae.shape[0]
        Be = _mat(S, w, me, p)
        w += me * p
        re = _vec(S, w, me)
        w += me
        _level_residual(Ae, be, Zp, x_p, Be, re)
        nd = 0  # damped directions
        dm = me if damping > 0.0 else 0  # the SVD's scratch, when damped
        dp = p if damping > 0.0 else 0
        W = _mat(S, w, dm, dp)
        w += dm * dp
        V = _mat(S, w, dp, dp)
        w += dp * dp
        sig = _vec(S, w, dp)
        w += dp
        lam = _vec(S, w, dp)
        w += dp
        if damping > 0.0 and me > 0:
            nd, part = _damping_of(Be, W, V, sig, lam, rank_tol, damping, band)
        E = _mat(S, w, me + mi + nd, nv)
        w += (me + mi + nd) * nv
        e = _vec(S, w, me + mi + nd)
        w += me + mi + nd
        _zero2(E)
        _zero(e)
        _copy2(E[:me, :p], Be)
        _copy(e[:me], re)
        for a in range(mi):
            E[me + a, p + a] = 1.0
        if nd:
            _damping_rows(E, me + mi, V, lam)
    v0 = _vec(S, w, nv)
    w += nv
    _zero(v0)
    if has_guess:
        _copy(v0[:p], y_guess)
    if mi:
        for a in range(mi):
            r = 0.0
            for j in range(p):
                r += G[a, j] * v0[j]
            v0[p + a] = min(max(r, lo_all[a]), hi_all[a]) - r
    v = _vec(S, w, nv)
    w += nv
    strong = _vec(SI, wi, mg)
    wi += mg
    settled = _polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v0, True, feas_tol, _rest(S, w),
                      _rest(SI, wi), v, strong)
    if not settled:  # the exact steps did not settle: the dual active set's answer instead
        return _level_qp_hinge(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess,
                               has_guess, min_norm, feas_tol, relax_tol, rank_tol, damping,
                               band, S, SI, y_out, own, inh)
    for a in range(mi):
        own[a] = strong[a]
    for b in range(m_c):
        inh[b] = reach[b] if strong[mi + b] else -1
    _copy(y_out, v[:p])
    return settled, m_c, part


# ------------------------------------------------------------------ null-space updates
@_declared(_V, _M, _I, _V, _S)
def _orthogonalise(x, Z, p, out, S):
    """``out = x - Z_p Z_pᵀ x`` (the component of x in span(Z[:, :p]) removed); out does not
    alias x. Four entries at a time (four independent sums; each sum in the order of one at
    a time: the same bits). Scratch: p floats."""
    n = x.shape[0]
    if p == 0:
        _copy(out[:], x)
        return
    c = _vec(S, 0, p)
    for j in range(0, p, 4):  # c = Z_pᵀ x, each sum over the rows in order
        nb = min(4, p - j)  # a short block repeats column j, not written
        j1 = j + 1 if nb > 1 else j
        j2 = j + 2 if nb > 2 else j
        j3 = j + 3 if nb > 3 else j
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for t in range(n):
            xt = x[t]
            zt = Z[t]
            a0 += zt[j] * xt
            a1 += zt[j1] * xt
            a2 += zt[j2] * xt
            a3 += zt[j3] * xt
        c[j] = a0
        if nb > 1:
            c[j1] = a1
        if nb > 2:
            c[j2] = a2
        if nb > 3:
            c[j3] = a3
    for i in range(0, n, 4):  # out = x - Z_p c, each from x_i down the columns in order
        nb = min(4, n - i)
        i1 = i + 1 if nb > 1 else i
        i2 = i + 2 if nb > 2 else i
        i3 = i + 3 if nb > 3 else i
        z0 = Z[i]
        z1 = Z[i1]
        z2 = Z[i2]
        z3 = Z[i3]
        a0 = x[i]
        a1 = x[i1]
        a2 = x[i2]
        a3 = x[i3]
        for j in range(p):
            cj = c[j]
            a0 -= z0[j] * cj
            a1 -= z1[j] * cj
            a2 -= z2[j] * cj
            a3 -= z3[j] * cj
        out[i] = a0
        if nb > 1:
            out[i1] = a1
        if nb > 2:
            out[i2] = a2
        if nb > 3:
            out[i3] = a3


@_called_at(_I, _M, _I, _M, _F, _V, _V, _S, _SI, _IC)
def _null_update(Z, p, P, rank_tol, x, xp_out, S, SI, fns):
    """Z <- Z null(P Z) (columns 0..p'-1), x_p <- x minus its component in span(Z'); returns p'.
    Scratch: P Z (m x p), its factors (3 p x p + p x m + p), the new basis (n x p). ``fns``:
    as :func:`run_program`'s (the factors by address)."""
    n = Z.shape[0]
    m = P.shape[0]
    B = _mat(S, 0, m, p)
    w = m * p
    FV = _mat(S, w, p, p)
    w += p * p
    fs = _vec(S, w, p)
    w += p
    FU = _mat(S, w, p, m)
    w += p * m
    FN = _mat(S, w, p, p)
    w += p * p
    _mm(P, Z[:, :p], B)
    rank, implicit, _ = _min_norm_factor_at(fns, (B, rank_tol, 0.0, 0.0, _rest(S, w), SI, FV, fs,
                                                  FU, FN))
    q = p - rank
    if implicit:
        _null_apply(Z, p, FN, rank, _rest(S, w))
    elif q:
        Znew = _mat(S, w, n, q)
        _mm(Z[:, :p], FN[:, :q], Znew)
        _copy2(Z[:, :q], Znew)
    _orthogonalise(x, Z, q, xp_out, _rest(S, w))
    return q
