"""The compiled cascade kernel (numba, nopython): the strict HQP cascade of :mod:`hqp_bench.qp.hqp`
written over preallocated snapshot buffers, one call per cascade.

This module is imported only through :mod:`hqp_bench.qp.core`, which handles numba's absence or a
failed build. It implements, level by level, exactly the algorithm of
:meth:`hqp_bench.qp.hqp.HierarchicalQP.begin` / ``push`` / ``finish`` (the *reference* core):

* hard equality rows pinned (``x = x_p + Z y``, eq. 5), hard inequality rows inherited;
* an equality level in closed form (minimum-norm least squares of ``A Z y = b - A x_p``),
  accepted when it satisfies the inherited inequality rows;
* an inequality-only level already satisfied at the current optimum merely inherited;
* otherwise the level QP over ``(y, slacks)`` by the exact primal active-set step (KKT-checked),
  the rows with a non-zero slack or a non-zero multiplier pinned, the satisfied ones inherited;
* blended bounds (eq. 11/17, ``β l + (1-β) A x_ref``) computed here from the offset cascade's
  solution, but only for a level that still has freedom (an offset never needed is never asked
  for);
* the minimum-norm finish.

The rank of every ``A Z`` is decided by an SVD (``σ > rank_tol max(1, σ_max)``), the test the
reference applies whenever its pivoted QR cannot prove full rank; both give the same solution
up to rounding. What the active-set step cannot settle is reported (``UNSETTLED``) and the
caller solves that cascade with the reference core, whose QP backend (proxsuite, quadprog)
decides it.

State of a cascade after ``j`` levels is snapshot ``j`` of its slot ``k``: ``x``, ``x_p``,
``Z[:, :p]``, and the inherited rows ``C[:mc]`` (rows only ever append, so a snapshot of the
rows is a count). A cascade that shares a prefix with one solved before starts from that one's
snapshot (copied), a cascade that needs an offset solution stops at that level (status
``NEED_REF``) and resumes from its own snapshot once the offset is known.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

# Declared argument types for the helpers called from several places: one compiled
# specialisation each (numba would otherwise compile one per layout, 'C' or a strided view,
# and one per literal constant argument: 24 specialisations of 18 functions, _level_qp three
# times). 'A' layout accepts every array the kernel passes.
_V = types.float64[:]
_M = types.float64[:, :]
_I = types.int64
_F = types.float64
_B = types.boolean

# The status codes live in hqp_bench.qp.core; numba freezes them into the compiled code, and its
# cache is keyed on this file: touch it if they ever change.
from hqp_bench.qp.core import BAD_ROWS, INFEASIBLE, NEED_REF, NUMERICAL, SOLVED, UNSETTLED  # noqa: E402

_BIG = 1e20


@njit((_V, _V), cache=True)
def _copy(dst, src):
    """``dst[:] = src`` (same length) as a loop: numba compiles every array-to-array
    assignment with a shape-mismatch error path whose message formatting cost seconds of
    build time; the kernel's shapes always match."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit((_M, _M), cache=True)
def _copy2(dst, src):
    """``dst[:, :] = src`` (same shape) as a loop (see :func:`_copy`)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@njit((_M, _M), cache=True)
def _mm(A, B):
    """A @ B by loops (any layout, empty dimensions allowed; these matrices are tiny)."""
    m, kk = A.shape
    nb = B.shape[1]
    out = np.zeros((m, nb))
    for i in range(m):
        for t in range(kk):
            a = A[i, t]
            if a != 0.0:
                for j in range(nb):
                    out[i, j] += a * B[t, j]
    return out


@njit((_M, _V), cache=True)
def _mv(A, v):
    m, kk = A.shape
    out = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for t in range(kk):
            acc += A[i, t] * v[t]
        out[i] = acc
    return out


@njit(cache=True)
def _mtm(E):
    m, kk = E.shape
    out = np.zeros((kk, kk))
    for t in range(m):
        for i in range(kk):
            a = E[t, i]
            if a != 0.0:
                for j in range(kk):
                    out[i, j] += a * E[t, j]
    return out


@njit((_M, _V), cache=True)
def _mtv(E, e):
    m, kk = E.shape
    out = np.zeros(kk)
    for t in range(m):
        a = e[t]
        for i in range(kk):
            out[i] += E[t, i] * a
    return out


@njit((_M, _V, _V, _I, _V, _F), cache=True)
def _feasible(C, lo, hi, mc, x, feas_tol):
    if mc == 0:
        return True
    worst = -np.inf
    n = x.shape[0]
    ok = True
    for i in range(mc):
        cx = 0.0
        for j in range(n):
            cx += C[i, j] * x[j]
        d = max(lo[i] - cx, cx - hi[i])
        if d > worst:
            worst = d
        tol = feas_tol * (1.0 + abs(cx))
        if cx < lo[i] - tol or cx > hi[i] + tol:
            ok = False
    if worst <= feas_tol:
        return True
    return ok


@njit(cache=True)
def _jacobi(B):
    """One-sided (Hestenes) Jacobi SVD of B (m x p): (W, V) with B V = W, V orthogonal and the
    columns of W mutually orthogonal (their norms are the singular values). For the small
    matrices of a cascade it is several times faster than LAPACK's gesdd and as accurate."""
    m, p = B.shape
    W = B.copy()
    V = np.eye(p)
    frob2 = 0.0
    for r in range(m):
        for j in range(p):
            frob2 += W[r, j] * W[r, j]
    floor = 1e-32 * frob2  # columns shorter than 1e-16 ||B|| are numerically zero: left alone
    for _ in range(40):
        rotated = False
        for i in range(p - 1):
            for j in range(i + 1, p):
                a = 0.0
                b = 0.0
                g = 0.0
                for r in range(m):
                    wi = W[r, i]
                    wj = W[r, j]
                    a += wi * wi
                    b += wj * wj
                    g += wi * wj
                if a <= floor or b <= floor or abs(g) <= 1e-15 * np.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for r in range(m):
                    wi = W[r, i]
                    wj = W[r, j]
                    W[r, i] = c * wi - s * wj
                    W[r, j] = s * wi + c * wj
                for r in range(p):
                    vi = V[r, i]
                    vj = V[r, j]
                    V[r, i] = c * vi - s * vj
                    V[r, j] = s * vi + c * vj
        if not rotated:
            break
    return W, V


@njit(cache=True)
def _qr_factor(B, rank_tol):
    """The minimum-norm factors of a full-rank B (m x p) by Householder QR with column
    pivoting, as the reference's ``_factorise``: of Bᵀ when m <= p (wide), of B otherwise
    (tall). Full rank is accepted when ``|R_kk| > 1e3 rank_tol max(1, |R_11|)`` (the
    Faddeev-Kublanovskaya bound then implies the SVD's rank test); returns (ok, Vr, sr, Urt,
    null) in :func:`_min_norm_factor`'s form (``sr`` = 1)."""
    m, p = B.shape
    wide = m <= p
    r = p if wide else m
    k = m if wide else p
    M = np.empty((r, k))
    for i in range(r):
        for j in range(k):
            M[i, j] = B[j, i] if wide else B[i, j]
    perm = np.arange(k)
    V = np.zeros((r, k))
    for j in range(k):
        best = j
        bn = -1.0
        for c in range(j, k):
            acc = 0.0
            for i in range(j, r):
                acc += M[i, c] * M[i, c]
            if acc > bn:
                bn = acc
                best = c
        if best != j:
            for i in range(r):
                tmp = M[i, j]
                M[i, j] = M[i, best]
                M[i, best] = tmp
            tp = perm[j]
            perm[j] = perm[best]
            perm[best] = tp
        nx = np.sqrt(bn)
        if nx == 0.0:
            return (False, np.zeros((p, 0)), np.zeros(0), np.zeros((0, m)), np.eye(p))
        alpha = -nx if M[j, j] >= 0.0 else nx
        vv = 0.0
        for i in range(j, r):
            V[i, j] = M[i, j]
        V[j, j] -= alpha
        for i in range(j, r):
            vv += V[i, j] * V[i, j]
        for c in range(j, k):
            dot = 0.0
            for i in range(j, r):
                dot += V[i, j] * M[i, c]
            f = 2.0 * dot / vv
            for i in range(j, r):
                M[i, c] -= f * V[i, j]
        for i in range(j + 1, r):
            M[i, j] = 0.0
        M[j, j] = alpha
    d0 = abs(M[0, 0])
    if not abs(M[k - 1, k - 1]) > 1e3 * rank_tol * max(1.0, d0):
        return (False, np.zeros((p, 0)), np.zeros(0), np.zeros((0, m)), np.eye(p))
    # Q (r x r) = H_0 H_1 ... H_{k-1}
    Q = np.eye(r)
    for j in range(k - 1, -1, -1):
        vv = 0.0
        for i in range(j, r):
            vv += V[i, j] * V[i, j]
        for c in range(r):
            dot = 0.0
            for i in range(j, r):
                dot += V[i, j] * Q[i, c]
            f = 2.0 * dot / vv
            for i in range(j, r):
                Q[i, c] -= f * V[i, j]
    # X = R⁻¹ (k x k, upper triangular) by back substitution
    X = np.zeros((k, k))
    for c in range(k):
        for i in range(c, -1, -1):
            acc = 1.0 if i == c else 0.0
            for t in range(i + 1, c + 1):
                acc -= M[i, t] * X[t, c]
            X[i, c] = acc / M[i, i]
    sr = np.ones(k)
    if wide:
        # Bᵀ[:, perm] = Q R: B[perm] = Rᵀ Q₁ᵀ, y = Q₁ R⁻ᵀ r[perm]; null(B) = Q₂
        Vr = np.empty((p, k))
        for i in range(p):
            for j in range(k):
                Vr[i, j] = Q[i, j]
        Urt = np.zeros((k, m))
        for i in range(k):
            for j in range(k):
                Urt[i, perm[j]] = X[j, i]
        null = np.empty((p, p - k))
        for i in range(p):
            for j in range(p - k):
                null[i, j] = Q[i, k + j]
        return (True, Vr, sr, Urt, null)
    # B[:, perm] = Q₁ R: y[perm] = R⁻¹ Q₁ᵀ r
    Vr = np.zeros((p, k))
    for i in range(k):
        for j in range(k):
            Vr[perm[i], j] = X[i, j]
    Urt = np.empty((k, m))
    for i in range(k):
        for j in range(m):
            Urt[i, j] = Q[j, i]
    return (True, Vr, sr, Urt, np.zeros((p, 0)))


@njit(cache=True)
def _min_norm_factor(B, rank_tol):
    """(Vr, sr, Ur_t, null) of B (m x p): y = Vr @ ((Ur_t @ r) / sr), null(B) = null.

    As the reference (``HierarchicalQP._factorise``): up to 7 rows and columns, a pivoted QR
    when it proves full rank (:func:`_qr_factor`); otherwise the rank is the SVD's,
    ``σ > rank_tol max(1, σ_max)``: Jacobi for up to 16 columns, LAPACK's SVD
    (numpy.linalg.svd) beyond."""
    m, p = B.shape
    if m == 0 or p == 0:
        return (np.zeros((p, 0)), np.zeros(0), np.zeros((0, m)), np.eye(p))
    if max(m, p) <= 7:
        ok, Vr, sr, Urt, null = _qr_factor(B, rank_tol)
        if ok:
            return (Vr, sr, Urt, null)
    if p <= 16:
        W, V = _jacobi(B)
        sig = np.empty(p)
        smax = 0.0
        for j in range(p):
            acc = 0.0
            for r in range(m):
                acc += W[r, j] * W[r, j]
            sig[j] = np.sqrt(acc)
            if sig[j] > smax:
                smax = sig[j]
        tol = rank_tol * max(1.0, smax)
        rank = 0
        for j in range(p):
            if sig[j] > tol:
                rank += 1
        Vr = np.empty((p, rank))
        sr = np.empty(rank)
        Urt = np.empty((rank, m))
        null = np.empty((p, p - rank))
        a = 0
        b = 0
        for j in range(p):
            if sig[j] > tol:
                _copy(Vr[:, a], V[:, j])
                sr[a] = sig[j]
                for r in range(m):
                    Urt[a, r] = W[r, j] / sig[j]
                a += 1
            else:
                _copy(null[:, b], V[:, j])
                b += 1
        return (Vr, sr, Urt, null)
    U, s, Vt = np.linalg.svd(B, full_matrices=True)
    tol = rank_tol * max(1.0, s[0] if s.shape[0] else 0.0)
    rank = 0
    for i in range(s.shape[0]):
        if s[i] > tol:
            rank += 1
    Vr = np.ascontiguousarray(Vt[:rank].T)
    Urt = np.ascontiguousarray(U[:, :rank].T)
    null = np.ascontiguousarray(Vt[rank:].T)
    return (Vr, s[:rank].copy(), Urt, null)


@njit(cache=True)
def _lstsq(K, rhs, rcond):
    """Minimum-norm least squares (numpy.linalg.lstsq's answer: singular values below
    ``rcond σ_max`` dropped), by the Jacobi SVD; only for a singular KKT system."""
    W, V = _jacobi(K)
    m, p = K.shape
    sig = np.empty(p)
    smax = 0.0
    for j in range(p):
        acc = 0.0
        for r in range(m):
            acc += W[r, j] * W[r, j]
        sig[j] = np.sqrt(acc)
        smax = max(smax, sig[j])
    out = np.zeros(p)
    for j in range(p):
        if sig[j] > rcond * smax:
            c = 0.0
            for r in range(m):
                c += W[r, j] * rhs[r]
            c /= sig[j] * sig[j]
            for i in range(p):
                out[i] += V[i, j] * c
    return out


@njit(cache=True)
def _factor_solve(Vr, sr, Urt, r):
    z = _mv(Urt, r)
    for i in range(z.shape[0]):
        z[i] /= sr[i]
    return _mv(Vr, z)


@njit(cache=True)
def _lu_solve(K, rhs):
    """Gaussian elimination with partial pivoting (LAPACK dgesv's algorithm); ok is False
    when a pivot is exactly zero (dgesv's info > 0)."""
    n = K.shape[0]
    a = K.copy()
    b = rhs.copy()
    for c in range(n):
        piv = c
        best = abs(a[c, c])
        for r in range(c + 1, n):
            v = abs(a[r, c])
            if v > best:
                best = v
                piv = r
        if best == 0.0:
            return b, False
        if piv != c:
            for j in range(n):
                t = a[c, j]
                a[c, j] = a[piv, j]
                a[piv, j] = t
            t = b[c]
            b[c] = b[piv]
            b[piv] = t
        inv = 1.0 / a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, n):
                    a[r, j] -= f * a[c, j]
                b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, n):
            acc -= a[c, j] * b[j]
        b[c] = acc / a[c, c]
    return b, True


@njit(cache=True)
def _polish(E, e, G, lo, hi, lo_r, hi_r, v, cold, feas_tol, max_iter=25):
    """Exact ``min ||E v - e||`` s.t. ``lo <= G v <= hi`` by primal active-set steps from ``v``
    (HierarchicalQP._polish). Returns (settled, v, strong)."""
    nv = E.shape[1]
    mg = G.shape[0]
    EtE = _mtm(E)
    Ete = _mtv(E, e)
    tr = 0.0
    for i in range(nv):
        tr += EtE[i, i]
    delta = 1e-12 * max(1.0, tr / max(nv, 1))
    for i in range(nv):
        EtE[i, i] += delta
    gv = _mv(G, v)
    at_lo = np.zeros(mg, dtype=np.bool_)
    at_hi = np.zeros(mg, dtype=np.bool_)
    n_act = 0
    for i in range(mg):
        tol = 1e-5 * (1.0 + abs(gv[i]))
        at_lo[i] = gv[i] - lo_r[i] <= tol
        at_hi[i] = (hi_r[i] - gv[i] <= tol) and not at_lo[i]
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
        at_lo[:] = False
        at_hi[:] = False
        at_lo[last] = keep_lo
        at_hi[last] = keep_hi
    scale = 1.0
    amax = 0.0
    for i in range(nv):
        if abs(Ete[i]) > amax:
            amax = abs(Ete[i])
    scale += amax
    strong = np.zeros(mg, dtype=np.bool_)
    idx = np.empty(mg, dtype=np.int64)
    for _ in range(max_iter):
        k = 0
        for i in range(mg):
            if at_lo[i] or at_hi[i]:
                idx[k] = i
                k += 1
        K = np.zeros((nv + k, nv + k))
        rhs = np.zeros(nv + k)
        _copy2(K[:nv, :nv], EtE)
        _copy(rhs[:nv], Ete)
        for a in range(k):
            i = idx[a]
            for j in range(nv):
                K[nv + a, j] = G[i, j]
                K[j, nv + a] = G[i, j]
            rhs[nv + a] = lo[i] if at_lo[i] else hi[i]
        sol, ok = _lu_solve(K, rhs)
        if ok:
            big = 0.0
            fin = True
            for i in range(sol.shape[0]):
                if not np.isfinite(sol[i]):
                    fin = False
                elif abs(sol[i]) > big:
                    big = abs(sol[i])
            ok = fin and big <= 1e12 * scale
        if not ok:
            sol = _lstsq(K, rhs, 2.220446049250313e-16 * (nv + k))
        v_new = sol[:nv]
        if k:
            worst_res = -2.0
            worst = -1
            bad = False
            for a in range(k):
                i = idx[a]
                t = lo[i] if at_lo[i] else hi[i]
                gx = 0.0
                for j in range(nv):
                    gx += G[i, j] * v_new[j]
                res = abs(gx - t)
                if res > feas_tol * (1.0 + abs(t)):
                    bad = True
                if i == last:
                    res = -1.0
                if res > worst_res:
                    worst_res = res
                    worst = i
            if bad:
                at_lo[worst] = False
                at_hi[worst] = False
                continue
        gn = _mv(G, v_new)
        vmax = -np.inf
        vi = -1
        for i in range(mg):
            ftol = 1e-9 * (1.0 + abs(gn[i]))
            d = max(lo_r[i] - ftol - gn[i], gn[i] - hi_r[i] - ftol)
            if d > vmax or vi < 0:
                vmax = d
                vi = i
        if mg and vmax > 0:
            if gn[vi] < lo_r[vi]:
                at_lo[vi] = True
            else:
                at_hi[vi] = True
            last = vi
            continue
        if not k:
            return True, v_new.copy(), strong
        ltol = 1e-9 * scale
        wmax = -np.inf
        wi = -1
        for a in range(k):
            i = idx[a]
            lam = -sol[nv + a]
            w = -lam if at_lo[i] else lam
            if w > wmax or wi < 0:
                wmax = w
                wi = i
        if wmax <= ltol:
            for a in range(k):
                if abs(sol[nv + a]) > 1e3 * ltol:
                    strong[idx[a]] = True
            return True, v_new.copy(), strong
        at_lo[wi] = False
        at_hi[wi] = False
    return False, v, strong


@njit((_V, _M, _I, _M, _V, _M, _V, _V, _M, _V, _V, _I, _V, _B, _B, _F, _F), cache=True)
def _level_qp(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess, has_guess,
              min_norm, feas_tol, relax_tol):
    """One level as a QP in ``v = (y, s)`` (HierarchicalQP._solve_level_qp), by the exact
    active-set step. Returns (settled, y, strong rows of the level's Ai, strong inherited
    row indices into C (−1 padded))."""
    n = x_p.shape[0]
    mi = Ai.shape[0]
    Zp = Z[:, :p]
    # inherited rows that a free direction reaches
    CZall = _mm(C[:mc], Zp)
    reach = np.empty(mc, dtype=np.int64)
    m_c = 0
    for i in range(mc):
        big = 0.0
        for j in range(p):
            if abs(CZall[i, j]) > big:
                big = abs(CZall[i, j])
        if big > 1e-12:
            reach[m_c] = i
            m_c += 1
    mg = mi + m_c
    nv = p + mi
    G = np.zeros((mg, nv))
    lo_all = np.empty(mg)
    hi_all = np.empty(mg)
    slack = np.zeros(mg)
    if mi:
        AiZ = _mm(Ai, Zp)
        ax = _mv(Ai, x_p)
        for a in range(mi):
            for j in range(p):
                G[a, j] = AiZ[a, j]
            G[a, p + a] = 1.0
            lo_all[a] = li[a] - ax[a]
            hi_all[a] = ui[a] - ax[a]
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
    lo_x = lo_all.copy()
    hi_x = hi_all.copy()
    for a in range(mi, mg):
        lo_x[a] += slack[a]
        hi_x[a] -= slack[a]
    if min_norm:
        E = np.eye(p)
        e = np.zeros(p)
    else:
        me = Ae.shape[0]
        Be = _mm(Ae, Zp)
        re = be - _mv(Ae, x_p)
        E = np.zeros((me + mi, nv))
        e = np.zeros(me + mi)
        _copy2(E[:me, :p], Be)
        _copy(e[:me], re)
        for a in range(mi):
            E[me + a, p + a] = 1.0
    v0 = np.zeros(nv)
    if has_guess:
        _copy(v0[:p], y_guess)
    if mi:
        for a in range(mi):
            r = 0.0
            for j in range(p):
                r += G[a, j] * v0[j]
            v0[p + a] = min(max(r, lo_all[a]), hi_all[a]) - r
    settled, v, strong = _polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v0, True, feas_tol)
    own = strong[:mi].copy()
    inh = np.full(m_c, -1, dtype=np.int64)
    for b in range(m_c):
        if strong[mi + b]:
            inh[b] = reach[b]
    return settled, v[:p].copy(), own, inh


@njit(cache=True)
def _null_update(Z, p, P, rank_tol, x, xp_out):
    """Z <- Z null(P Z) (columns 0..p'-1), x_p <- x minus its component in span(Z'); returns p'."""
    B = _mm(P, Z[:, :p])
    _, _, _, null = _min_norm_factor(B, rank_tol)
    q = null.shape[1]
    if q:
        Znew = _mm(Z[:, :p], null)
        _copy2(Z[:, :q], Znew)
    _orthogonalise(x, Z, q, xp_out)
    return q


@njit(cache=True)
def _orthogonalise(x, Z, p, out):
    n = x.shape[0]
    if p == 0:
        _copy(out[:], x)
        return
    c = _mtv(Z[:, :p], x)
    for i in range(n):
        acc = x[i]
        for j in range(p):
            acc -= Z[i, j] * c[j]
        out[i] = acc


@njit(cache=True)
def _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, k_from, j_from, k_to, j_to):
    n = sZ.shape[2]
    _copy(sx[k_to, j_to], sx[k_from, j_from])
    _copy(sxp[k_to, j_to], sxp[k_from, j_from])
    p = sp[k_from, j_from]
    sp[k_to, j_to] = p
    for i in range(n):
        for j in range(p):
            sZ[k_to, j_to, i, j] = sZ[k_from, j_from, i, j]
    mc = smc[k_from, j_from]
    smc[k_to, j_to] = mc
    if k_from != k_to:
        _copy2(sC[k_to, :mc], sC[k_from, :mc])
        _copy(sclo[k_to, :mc], sclo[k_from, :mc])
        _copy(schi[k_to, :mc], schi[k_from, :mc])


@njit(cache=True)
def _begin(HA, hlo, hhi, k, sx, sxp, sZ, sp, sC, sclo, schi, smc, rank_tol, feas_tol, relax_tol):
    """Snapshot 0 of slot k from the hard rows. Returns (status, n_qp)."""
    n = sZ.shape[2]
    sx[k, 0] = 0.0
    sxp[k, 0] = 0.0
    Z = sZ[k, 0]
    Z[:, :] = 0.0
    for i in range(n):
        Z[i, i] = 1.0
    sp[k, 0] = n
    smc[k, 0] = 0
    mh = HA.shape[0]
    n_eq = 0
    for i in range(mh):
        if hlo[i] == hhi[i]:
            n_eq += 1
    status = SOLVED
    if n_eq:
        P = np.empty((n_eq, n))
        t = np.empty(n_eq)
        a = 0
        for i in range(mh):
            if hlo[i] == hhi[i]:
                _copy(P[a], HA[i])
                t[a] = hlo[i]
                a += 1
        Vr, sr, Urt, null = _min_norm_factor(P, rank_tol)
        xn = _factor_solve(Vr, sr, Urt, t)
        res = _mv(P, xn) - t
        for a in range(n_eq):
            if abs(res[a]) > feas_tol * (1.0 + abs(t[a])):
                status = INFEASIBLE
        q = null.shape[1]
        _copy2(Z[:, :q], null)
        sp[k, 0] = q
        _orthogonalise(xn, Z, q, sxp[k, 0])
        _copy(sx[k, 0], sxp[k, 0])
        if status != SOLVED:
            return status, 0
    mc = 0
    for i in range(mh):
        if hlo[i] != hhi[i] and (np.isfinite(hlo[i]) or np.isfinite(hhi[i])):
            _copy(sC[k, mc], HA[i])
            sclo[k, mc] = hlo[i]
            schi[k, mc] = hhi[i]
            mc += 1
    smc[k, 0] = mc
    if mc and not _feasible(sC[k], sclo[k], schi[k], mc, sx[k, 0], feas_tol):
        p = sp[k, 0]
        empty = np.zeros((0, n))
        settled, y, own, inh = _level_qp(sxp[k, 0], Z, p, empty, np.zeros(0), empty,
                                         np.zeros(0), np.zeros(0), sC[k], sclo[k], schi[k], mc,
                                         np.zeros(p), False, True, feas_tol, relax_tol)
        if not settled:
            return UNSETTLED, 1
        x = sxp[k, 0] + _mv(Z[:, :p], y)
        _copy(sx[k, 0], x)
        _orthogonalise(x, Z, p, sxp[k, 0])
        return SOLVED, 1
    return SOLVED, 0


@njit(cache=True)
def run_cascade(A, bnd, lvl, refs, HA, hb, sX, sZ, sI, sC, sCb, ctl, prm, x_out):
    """Solve levels j0.. of the cascade in slot k and its minimum-norm finish.

    Arguments are bundled (numba's dispatch costs per argument):

    * ``A`` (M, n) the levels' rows stacked; ``bnd`` (5, M): lower, upper, β, and (written)
      the blended lower and upper bounds used; ``lvl`` (4, L+1) int: row offsets (level i is
      rows ``lvl[0, i]:lvl[0, i+1]``), the offset solution each level blends towards (−1:
      none), and (written) the freedom entering each level and its level solves;
    * ``refs`` (R, n+1): the offset solutions, last column 1 once known; ``HA`` (mh, n) and
      ``hb`` (2, mh): the hard rows and their lower and upper bounds;
    * snapshots: ``sX`` (2, K, L+1, n) x and x_p, ``sZ`` (K, L+1, n, n), ``sI`` (2, K, L+1)
      p and the inherited row count, ``sC`` (K, rows, n) the inherited rows and ``sCb``
      (2, K, rows) their bounds (every view the kernel takes is contiguous: one compiled
      specialisation of each helper);
    * ``ctl`` int: in k, src_k, src_j, j0 (src_k < 0: start from the hard rows; else from
      snapshot (src_k, src_j), another cascade's prefix or this one's own when resuming);
      out status, level, offset needed, level solves of the hard rows;
      ``prm``: rank_tol, feas_tol, relax_tol; ``x_out`` the answer.
    """
    n = A.shape[1]
    lo = bnd[0]
    hi = bnd[1]
    beta = bnd[2]
    lo_b = bnd[3]
    hi_b = bnd[4]
    starts = lvl[0]
    ref_of = lvl[1]
    freedom = lvl[2]
    nqp = lvl[3]
    hlo = hb[0]
    hhi = hb[1]
    sx = sX[0]
    sxp = sX[1]
    sp = sI[0]
    smc = sI[1]
    sCr = sC
    sclo = sCb[0]
    schi = sCb[1]
    k = ctl[0]
    src_k = ctl[1]
    src_j = ctl[2]
    j0 = ctl[3]
    rank_tol = prm[0]
    feas_tol = prm[1]
    relax_tol = prm[2]
    info = ctl[4:]
    _run(A, lo, hi, beta, starts, ref_of, refs, HA, hlo, hhi, k, src_k, src_j, j0,
         sx, sxp, sZ, sp, sCr, sclo, schi, smc, lo_b, hi_b, freedom, nqp, x_out, info,
         rank_tol, feas_tol, relax_tol)


@njit(cache=True)
def _run(A, lo, hi, beta, starts, ref_of, refs, HA, hlo, hhi, k, src_k, src_j, j0,
         sx, sxp, sZ, sp, sC, sclo, schi, smc, lo_b, hi_b, freedom, nqp, x_out, info,
         rank_tol, feas_tol, relax_tol):
    L = starts.shape[0] - 1
    info[0] = SOLVED
    info[1] = -1
    info[2] = -1
    info[3] = 0
    if src_k < 0:
        st, q0 = _begin(HA, hlo, hhi, k, sx, sxp, sZ, sp, sC, sclo, schi, smc,
                        rank_tol, feas_tol, relax_tol)
        info[3] = q0
        if st != SOLVED:
            info[0] = st
            info[1] = -1
            return
        j0 = 0
    elif src_k != k or src_j != j0:
        _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, src_k, src_j, k, j0)
    n = A.shape[1]
    for i in range(j0, L):
        r0 = starts[i]
        r1 = starts[i + 1]
        m = r1 - r0
        # the state after level i starts as a copy of the state before it
        _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, k, i, k, i + 1)
        p = sp[k, i]
        freedom[i] = p
        nqp[i] = 0
        x = sx[k, i + 1]
        xp = sxp[k, i + 1]
        Z = sZ[k, i + 1]
        C = sC[k]
        clo = sclo[k]
        chi = schi[k]
        mc = smc[k, i]
        ref = ref_of[i]
        if p == 0 or ref < 0:
            for a in range(r0, r1):
                lo_b[a] = lo[a]
                hi_b[a] = hi[a]
        else:
            if refs[ref, n] == 0.0:
                info[0] = NEED_REF
                info[1] = i
                info[2] = ref
                return
            for a in range(r0, r1):
                rv = 0.0
                for j in range(n):
                    rv += A[a, j] * refs[ref, j]
                bb = beta[a]
                lo_b[a] = bb * lo[a] + (1.0 - bb) * rv if np.isfinite(lo[a]) else lo[a]
                hi_b[a] = bb * hi[a] + (1.0 - bb) * rv if np.isfinite(hi[a]) else hi[a]
        if p == 0:
            continue
        n_eq = 0
        n_in = 0
        for a in range(r0, r1):
            if lo_b[a] == hi_b[a]:
                n_eq += 1
            elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                n_in += 1
        if n_eq == 0 and n_in == 0:
            continue
        nqp[i] = 1
        info[3] += 1
        Ae = np.empty((n_eq, n))
        be = np.empty(n_eq)
        Ai = np.empty((n_in, n))
        li = np.empty(n_in)
        ui = np.empty(n_in)
        ie = 0
        ii = 0
        for a in range(r0, r1):
            if lo_b[a] == hi_b[a]:
                _copy(Ae[ie], A[a])
                be[ie] = lo_b[a]
                ie += 1
            elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                _copy(Ai[ii], A[a])
                li[ii] = lo_b[a]
                ui[ii] = hi_b[a]
                ii += 1
        Zp = Z[:, :p]
        y = np.zeros(p)
        if n_in == 0:
            # closed form: minimum-norm least squares in the null space
            Vr, sr, Urt, null = _min_norm_factor(_mm(Ae, Zp), rank_tol)
            y = _factor_solve(Vr, sr, Urt, be - _mv(Ae, xp))
            x_try = xp + _mv(Zp, y)
            if _feasible(C, clo, chi, mc, x_try, feas_tol):
                _copy(x[:], x_try)
                q = null.shape[1]
                if q:
                    _copy2(Z[:, :q], _mm(Zp, null))
                sp[k, i + 1] = q
                _orthogonalise(x_try, Z, q, xp)
                continue
        elif n_eq == 0:
            ax = _mv(Ai, x)
            sat = True
            for a in range(n_in):
                tol = feas_tol * (1.0 + abs(ax[a]))
                if ax[a] < li[a] - tol or ax[a] > ui[a] + tol:
                    sat = False
            if sat:
                for a in range(n_in):
                    _copy(C[mc + a], Ai[a])
                    clo[mc + a] = li[a]
                    chi[mc + a] = ui[a]
                smc[k, i + 1] = mc + n_in
                continue
        settled, yq, own, inh = _level_qp(xp, Z, p, Ae, be, Ai, li, ui, C, clo, chi, mc,
                                          y, n_in == 0, False, feas_tol, relax_tol)
        if not settled:
            info[0] = UNSETTLED
            info[1] = i
            return
        xn = xp + _mv(Zp, yq)
        fin = True
        for j in range(n):
            if not np.isfinite(xn[j]):
                fin = False
        if not fin:
            info[0] = NUMERICAL
            info[1] = i
            return
        _copy(x[:], xn)
        # pin equality rows, violated inequality rows and rows with a non-zero multiplier;
        # inherit the satisfied inequality rows
        n_pin = n_eq
        viol = np.zeros(n_in, dtype=np.bool_)
        if n_in:
            ax = _mv(Ai, xn)
            for a in range(n_in):
                w = min(max(ax[a], li[a]), ui[a]) - ax[a]
                viol[a] = abs(w) > feas_tol * (1.0 + abs(ax[a]))
                if viol[a]:
                    n_pin += 1
        for a in range(n_in):
            if own[a]:
                n_pin += 1
        for b in range(inh.shape[0]):
            if inh[b] >= 0:
                n_pin += 1
        if n_pin:
            P = np.empty((n_pin, n))
            a2 = 0
            # the order of the reference: the level's pinned rows in row order, then the
            # strong own rows, then the strong inherited rows
            ie = 0
            ii = 0
            for a in range(r0, r1):
                if lo_b[a] == hi_b[a]:
                    _copy(P[a2], A[a])
                    a2 += 1
                elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                    if viol[ii]:
                        _copy(P[a2], A[a])
                        a2 += 1
                    ii += 1
            for a in range(n_in):
                if own[a]:
                    _copy(P[a2], Ai[a])
                    a2 += 1
            for b in range(inh.shape[0]):
                if inh[b] >= 0:
                    _copy(P[a2], C[inh[b]])
                    a2 += 1
            sp[k, i + 1] = _null_update(Z, p, P, rank_tol, xn, xp)
        else:
            _orthogonalise(xn, Z, p, xp)
        add = 0
        for a in range(n_in):
            if not viol[a]:
                _copy(C[mc + add], Ai[a])
                clo[mc + add] = li[a]
                chi[mc + add] = ui[a]
                add += 1
        smc[k, i + 1] = mc + add
    # the minimum-norm finish
    _copy(x_out[:], sx[k, L])
    p = sp[k, L]
    if p == 0:
        return
    mc = smc[k, L]
    xp = sxp[k, L]
    if _feasible(sC[k], sclo[k], schi[k], mc, xp, feas_tol):
        _copy(x_out[:], xp)
        return
    empty = np.zeros((0, n))
    settled, y, own, inh = _level_qp(xp, sZ[k, L], p, empty, np.zeros(0), empty, np.zeros(0),
                                     np.zeros(0), sC[k], sclo[k], schi[k], mc, np.zeros(p),
                                     False, True, feas_tol, relax_tol)
    if not settled:
        info[0] = UNSETTLED
        info[1] = L
        return
    _copy(x_out[:], xp + _mv(sZ[k, L][:, :p], y))


@njit(cache=True)
def run_program(rows, fb, lv, rmap, refx, xs, meta, pref, refmap, roots, sX, sZ, sI, sC, sCb,
                prm, out):
    """Every cascade a tick needs, in one call (a :class:`~hqp_bench.transition.program.TickProgram`).

    The rows of the tick are written once, per task, into ``rows[:Rb]`` (bounds in
    ``fb[0:2, :Rb]``); ``rows[Rb:Rb+mh]`` are the hard rows. Each cascade ``c`` stacks its
    levels' rows from there (``rmap[i] = (source row, β index into prm)``) into its own rows
    ``meta[c, 0]:meta[c, 0] + meta[c, 1]`` and is then solved by :func:`_run` exactly as
    :func:`run_cascade` solves it: from the longest prefix (``pref[c, c2]``, entries in common)
    of a cascade already solved or started this call, stopping where a blended level needs its
    offset cascade (``refmap[meta[c, 4] + r]``), which is then solved first (a stack, not
    recursion), and resuming from its own snapshot. The cascades of ``roots`` are solved (and
    those they turn out to need: a blended level with no freedom left needs none).

    ``meta[c]`` = (first row, rows, first lv column, levels, first refx row, offsets, first
    rmap row); ``lv`` (4, ·): per level row offsets (relative to the cascade), offset index,
    and (written) freedom and level solves; ``refx`` rows: the offsets' solutions, last column
    1 once known; ``xs[c]`` the solution of cascade c. ``prm`` = rank_tol, feas_tol,
    relax_tol, then the β values the rows index. ``out`` = status, cascade, level, level
    solves (the sum over the calls of :func:`_run`), calls, then one flag per cascade (solved).
    """
    C = meta.shape[0]
    n = rows.shape[1]
    mh = meta[0, 7]
    hr0 = meta[0, 8]
    HA = rows[hr0:hr0 + mh]
    hlo = fb[0][hr0:hr0 + mh]
    hhi = fb[1][hr0:hr0 + mh]
    rank_tol = prm[0]
    feas_tol = prm[1]
    relax_tol = prm[2]
    reached = np.full(C, -1, dtype=np.int64)
    pending = np.full(C, -1, dtype=np.int64)
    done = np.zeros(C, dtype=np.bool_)
    stk = np.empty(C + 1, dtype=np.int64)
    info = np.zeros(4, dtype=np.int64)
    out[0] = SOLVED
    out[1] = -1
    out[2] = -1
    out[3] = 0
    out[4] = 0
    for c in range(C):
        out[5 + c] = 0
    lo = fb[0]
    hi = fb[1]
    bt = fb[2]
    for i in range(hr0 + mh):  # the tick's rows as written (the Python layer checks nothing)
        # lower > upper, a NaN bound, or an unreachable one (lower = +inf, upper = -inf)
        if not (lo[i] <= hi[i]) or lo[i] == np.inf or hi[i] == -np.inf:
            out[0] = BAD_ROWS
            out[2] = i
            return
        for j in range(n):
            if not np.isfinite(rows[i, j]):
                out[0] = BAD_ROWS
                out[2] = i
                return
    for ri in range(roots.shape[0]):
        sp = 0
        stk[sp] = roots[ri]
        sp += 1
        while sp > 0:
            c = stk[sp - 1]
            if done[c]:
                sp -= 1
                continue
            r0 = meta[c, 0]
            m = meta[c, 1]
            l0 = meta[c, 2]
            L = meta[c, 3]
            f0 = meta[c, 4]
            nr = meta[c, 5]
            g0 = meta[c, 6]
            if reached[c] < 0:
                # first visit: stack the cascade's rows and pick the longest solved prefix
                for i in range(m):
                    src = rmap[g0 + i, 0]
                    _copy(rows[r0 + i], rows[src])
                    lo[r0 + i] = lo[src]
                    hi[r0 + i] = hi[src]
                    bt[r0 + i] = prm[rmap[g0 + i, 1]]
                for r in range(nr):
                    refx[f0 + r, n] = 0.0
                best = -1
                blen = -1
                for c2 in range(C):
                    if reached[c2] >= 0:
                        ln = min(pref[c, c2], reached[c2])
                        if ln > blen:
                            blen = ln
                            best = c2
                if best < 0:
                    src_k, src_j, j0 = -1, 0, 0
                else:
                    src_k, src_j, j0 = best, blen, blen
            else:
                if pending[c] >= 0:
                    r = pending[c]
                    oc = refmap[f0 + r]
                    for j in range(n):
                        refx[f0 + r, j] = xs[oc, j]
                    refx[f0 + r, n] = 1.0
                    pending[c] = -1
                src_k, src_j, j0 = c, reached[c], reached[c]
            _run(rows[r0:r0 + m], lo[r0:r0 + m], hi[r0:r0 + m], bt[r0:r0 + m],
                 lv[0][l0:l0 + L + 1], lv[1][l0:l0 + L + 1], refx[f0:f0 + nr], HA, hlo, hhi,
                 c, src_k, src_j, j0, sX[0], sX[1], sZ, sI[0], sC, sCb[0], sCb[1], sI[1],
                 fb[3][r0:r0 + m], fb[4][r0:r0 + m], lv[2][l0:l0 + L + 1],
                 lv[3][l0:l0 + L + 1], xs[c], info, rank_tol, feas_tol, relax_tol)
            out[3] += info[3]
            out[4] += 1
            st = info[0]
            if st == NEED_REF:
                reached[c] = info[1]
                r = info[2]
                pending[c] = r
                oc = refmap[f0 + r]
                if not done[oc]:
                    if sp > C:  # a cycle of offsets cannot come from a spec; refuse it
                        out[0] = NUMERICAL
                        out[1] = c
                        return
                    stk[sp] = oc
                    sp += 1
            elif st == SOLVED:
                reached[c] = L
                done[c] = True
                out[5 + c] = 1
                sp -= 1
            else:
                out[0] = st
                out[1] = c
                out[2] = info[1]
                return
