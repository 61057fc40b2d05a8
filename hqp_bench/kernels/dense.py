"""Dense linear algebra of the cascade kernel over preallocated buffers: small loops, the
one-sided Jacobi SVD, the pivoted QR, the (damped) minimum-norm factors, least squares and LU.

Each routine is the numba twin of a numpy/LAPACK call of the reference core
(:mod:`hqp_bench.qp.hqp`), written so that it allocates nothing (its temporaries are carved from
the arena it is given: :mod:`.arena`) and forms every sum in the same order, so that both cores
give the same answers to the bit where they take the same path. The SVD is a one-sided Jacobi
SVD for any number of columns (LAPACK's, through ``numpy.linalg.svd``, would allocate its work
arrays on every call).

A wide level of more than 7 columns (a level's rows in a large null space, where the
reference takes LAPACK's SVD) has a path of its own: the QR of its transpose
(:func:`_wide_qr`, else the SVD of the transpose), its null space kept as Householder
reflectors and applied to the basis in compact WY form (:func:`_null_apply`), no p x p matrix
formed; there the sums run in several independent partial sums (:func:`_dot4`, blocks of rows),
a fixed order, and the answers agree with the reference's to rounding. Blocked loops elsewhere
(:func:`_feasible`, :func:`_mm_cols`, :func:`_mv4`) keep each sum's order: the same bits.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

# CALLED_AT: build's compile listener reads it from the module of a helper called by address
from hqp_bench.kernels.arena import (CALLED_AT, _B, _F, _I, _IV, _M, _MC, _S, _SI, _V, _VC, _at,  # noqa: F401
                                     _called_at, _declared, _mat, _rest, _vec)
from hqp_bench.kernels.build import require_keyed_cache

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

# ------------------------------------------------------------------ small loops
@_declared(_V,)
def _zero(v):
    """``v[:] = 0`` (what np.zeros gave)."""
    for i in range(v.shape[0]):
        v[i] = 0.0


@_declared(_M,)
def _zero2(M):
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            M[i, j] = 0.0


@_declared(_IV, _I)
def _ifill(v, value):
    for i in range(v.shape[0]):
        v[i] = value


@_declared(_M,)
def _eye(M):
    """``M`` (square) set to the identity (what np.eye gave)."""
    _zero2(M)
    for i in range(M.shape[0]):
        M[i, i] = 1.0


@_declared(_V, _V)
def _copy(dst, src):
    """``dst[:] = src`` (same length) as a loop: numba compiles every array-to-array
    assignment with a shape-mismatch error path whose message formatting cost seconds of
    build time; the kernel's shapes always match."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@_declared(_M, _M)
def _copy2(dst, src):
    """``dst[:, :] = src`` (same shape) as a loop (see :func:`_copy`)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@_declared(_M, _M, _M)
def _mm(A, B, out):
    """``out = A @ B`` by loops (out (m, nb), not aliasing A or B; any layout, empty
    dimensions allowed; these matrices are tiny)."""
    m, kk = A.shape
    nb = B.shape[1]
    _zero2(out)
    for i in range(m):
        for t in range(kk):
            a = A[i, t]
            if a != 0.0:
                for j in range(nb):
                    out[i, j] += a * B[t, j]


@njit(cache=True, _nrt=False)
def _mm_cols(A, Z, p, out):
    """``out = A @ Z[:, :p]`` (out (m, p)), each entry's sum over Z's rows in the order of
    :func:`_mm` (the same bits), two rows of A by four columns of Z at a time: eight
    independent sums share each load (a level's ``A Z`` at n = 56 took 6.9 µs by :func:`_mm`,
    3.7 µs so)."""
    m, n = A.shape
    for i in range(0, m, 2):
        two = i + 1 < m
        ai = A[i]
        bi = A[i + 1] if two else ai
        for j in range(0, p, 4):
            nj = min(4, p - j)  # a short block repeats column j, not written
            j1 = j + 1 if nj > 1 else j
            j2 = j + 2 if nj > 2 else j
            j3 = j + 3 if nj > 3 else j
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            b0 = 0.0
            b1 = 0.0
            b2 = 0.0
            b3 = 0.0
            for t in range(n):
                a = ai[t]
                b = bi[t]
                z0 = Z[t, j]
                z1 = Z[t, j1]
                z2 = Z[t, j2]
                z3 = Z[t, j3]
                a0 += a * z0
                a1 += a * z1
                a2 += a * z2
                a3 += a * z3
                b0 += b * z0
                b1 += b * z1
                b2 += b * z2
                b3 += b * z3
            out[i, j] = a0
            if nj > 1:
                out[i, j1] = a1
            if nj > 2:
                out[i, j2] = a2
            if nj > 3:
                out[i, j3] = a3
            if two:
                out[i + 1, j] = b0
                if nj > 1:
                    out[i + 1, j1] = b1
                if nj > 2:
                    out[i + 1, j2] = b2
                if nj > 3:
                    out[i + 1, j3] = b3


@_declared(_M, _V, _V)
def _mv(A, v, out):
    """``out = A @ v`` (out (m,), not aliasing v)."""
    m, kk = A.shape
    for i in range(m):
        acc = 0.0
        for t in range(kk):
            acc += A[i, t] * v[t]
        out[i] = acc


@_declared(_MC, _MC)
def _mtm(E, out):
    """``out = Eᵀ E`` (out (k, k))."""
    m, kk = E.shape
    _zero2(out)
    for t in range(m):
        for i in range(kk):
            a = E[t, i]
            if a != 0.0:
                for j in range(kk):
                    out[i, j] += a * E[t, j]


@_declared(_M, _V, _V)
def _mtv(E, e, out):
    """``out = Eᵀ e`` (out (k,))."""
    m, kk = E.shape
    _zero(out)
    for t in range(m):
        a = e[t]
        for i in range(kk):
            out[i] += E[t, i] * a


@_declared(_M, _V, _V, _I, _V, _F)
def _feasible(C, lo, hi, mc, x, feas_tol):
    """Whether ``x`` satisfies the rows ``C[:mc]`` (``lo <= C x <= hi``): within ``feas_tol``
    absolutely, or each row within ``feas_tol (1 + |C_i x|)``. Four rows at a time (four
    independent sums; each row's sum in column order, as one at a time)."""
    if mc == 0:
        return True
    worst = -np.inf
    n = x.shape[0]
    ok = True
    for i0 in range(0, mc, 4):
        nb = min(4, mc - i0)  # a short block repeats row i0
        r0 = C[i0]
        r1 = C[i0 + 1] if nb > 1 else r0
        r2 = C[i0 + 2] if nb > 2 else r0
        r3 = C[i0 + 3] if nb > 3 else r0
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        for j in range(n):
            xj = x[j]
            c0 += r0[j] * xj
            c1 += r1[j] * xj
            c2 += r2[j] * xj
            c3 += r3[j] * xj
        for b in range(nb):
            cx = c0 if b == 0 else (c1 if b == 1 else (c2 if b == 2 else c3))
            i = i0 + b
            d = max(lo[i] - cx, cx - hi[i])
            if d > worst:
                worst = d
            tol = feas_tol * (1.0 + abs(cx))
            if cx < lo[i] - tol or cx > hi[i] + tol:
                ok = False
    if worst <= feas_tol:
        return True
    return ok


@njit(cache=True, _nrt=False)
def _mv4(A, v, out):
    """``out = A @ v`` as :func:`_mv` (each sum in column order: the same bits), four rows at
    a time (four independent sums)."""
    m, kk = A.shape
    for i in range(0, m, 4):
        nb = min(4, m - i)  # a short block repeats row i, not written
        r0 = A[i]
        r1 = A[i + 1] if nb > 1 else r0
        r2 = A[i + 2] if nb > 2 else r0
        r3 = A[i + 3] if nb > 3 else r0
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for t in range(kk):
            vt = v[t]
            a0 += r0[t] * vt
            a1 += r1[t] * vt
            a2 += r2[t] * vt
            a3 += r3[t] * vt
        out[i] = a0
        if nb > 1:
            out[i + 1] = a1
        if nb > 2:
            out[i + 2] = a2
        if nb > 3:
            out[i + 3] = a3


# ------------------------------------------------------------------ factorisations
@_declared(_MC, _MC, _MC)
def _jacobi(B, W, V):
    """One-sided (Hestenes) Jacobi SVD of B (m x p) into W (m x p) and V (p x p): B V = W, V
    orthogonal and the columns of W mutually orthogonal (their norms are the singular values).
    For the small matrices of a cascade it is several times faster than LAPACK's gesdd and as
    accurate."""
    m, p = B.shape
    _copy2(W, B)
    _eye(V)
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


@njit(cache=True, _nrt=False)
def _jacobi_sigma(B, W, V, sig):
    """:func:`_jacobi` of B, and its singular values (the norms of W's columns) into ``sig``;
    returns the largest (0 without columns)."""
    m, p = B.shape
    _jacobi(B, W, V)
    smax = 0.0
    for j in range(p):
        acc = 0.0
        for r in range(m):
            acc += W[r, j] * W[r, j]
        sig[j] = np.sqrt(acc)
        if sig[j] > smax:
            smax = sig[j]
    return smax


@_declared(_MC, _F, _F, _S, _SI, _MC, _VC, _MC, _MC)
def _qr_factor(B, rank_tol, floor, S, SI, FV, fs, FU, FN):
    """The minimum-norm factors of a full-rank B (m x p) by Householder QR with column
    pivoting, as the reference's ``_factorise``: of Bᵀ when m <= p (wide), of B otherwise
    (tall). Full rank is accepted when ``|R_kk| > 1e3 rank_tol max(1, |R_11|)`` (the
    Faddeev-Kublanovskaya bound then implies the SVD's rank test) and, with ``floor`` > 0,
    when ``1 / ||R⁻¹||_F >= floor``, which proves ``σ_min(B) >= floor`` (``||R⁻¹||_2 <=
    ||R⁻¹||_F``). Returns (ok, k) and, when ok, the factors of rank k = min(m, p) in
    :func:`_min_norm_factor`'s buffers (``sr`` = 1).
    Scratch: the factor M, the reflectors V (r x k each, r = max(m, p)), Q (r x r), R⁻¹
    (k x k); the pivots (k ints)."""
    m, p = B.shape
    wide = m <= p
    r = p if wide else m
    k = m if wide else p
    M = _mat(S, 0, r, k)
    for i in range(r):
        for j in range(k):
            M[i, j] = B[j, i] if wide else B[i, j]
    perm = _vec(SI, 0, k)
    for j in range(k):
        perm[j] = j
    V = _mat(S, r * k, r, k)
    _zero2(V)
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
            return False, 0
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
        return False, 0
    # Q (r x r) = H_0 H_1 ... H_{k-1}
    Q = _mat(S, 2 * r * k, r, r)
    _eye(Q)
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
    X = _mat(S, 2 * r * k + r * r, k, k)
    _zero2(X)
    for c in range(k):
        for i in range(c, -1, -1):
            acc = 1.0 if i == c else 0.0
            for t in range(i + 1, c + 1):
                acc -= M[i, t] * X[t, c]
            X[i, c] = acc / M[i, i]
    if floor > 0.0:
        fro = 0.0
        for i in range(k):
            for c in range(i, k):
                fro += X[i, c] * X[i, c]
        if fro * floor * floor > 1.0:
            return False, k
    for i in range(k):
        fs[i] = 1.0
    if wide:
        # Bᵀ[:, perm] = Q R: B[perm] = Rᵀ Q₁ᵀ, y = Q₁ R⁻ᵀ r[perm]; null(B) = Q₂
        for i in range(p):
            for j in range(k):
                FV[i, j] = Q[i, j]
        Urt = FU[:k, :m]
        _zero2(Urt)
        for i in range(k):
            for j in range(k):
                Urt[i, perm[j]] = X[j, i]
        for i in range(p):
            for j in range(p - k):
                FN[i, j] = Q[i, k + j]
        return True, k
    # B[:, perm] = Q₁ R: y[perm] = R⁻¹ Q₁ᵀ r
    Vr = FV[:, :k]
    _zero2(Vr)
    for i in range(k):
        for j in range(k):
            Vr[perm[i], j] = X[i, j]
    for i in range(k):
        for j in range(m):
            FU[i, j] = Q[j, i]
    return True, k


@njit(cache=True, _nrt=False)
def _damping_square(sig, smax, damping, band):
    """``λ²`` of a singular value ``sig`` (``σ_max`` = ``smax``) for ``Λ²`` = ``damping``:
    ``Λ² (1 - (σ / ε)²)²`` below ``ε = band max(1, σ_max)``, else 0
    (:func:`hqp_bench.qp.damping.damping_squares`)."""
    eps = band * max(1.0, smax)
    if damping <= 0.0 or sig >= eps:
        return 0.0
    t = sig / eps
    u = 1.0 - t * t
    return damping * u * u


@njit(cache=True, _nrt=False)
def _frobenius(B):
    """``||B||_F``."""
    acc = 0.0
    for i in range(B.shape[0]):
        for j in range(B.shape[1]):
            acc += B[i, j] * B[i, j]
    return np.sqrt(acc)


@_declared(_MC, _F, _F, _F, _S, _MC, _VC, _MC, _MC)
def _svd_factor(B, rank_tol, damping, band, S, FV, fs, FU, FN):
    """The factors of :func:`_min_norm_factor` by the Jacobi SVD, the rank ``σ > rank_tol
    max(1, σ_max)``; with ``damping`` (``Λ²``) > 0 each kept direction's step damped to ``σ /
    (σ² + λ²)`` (``fs`` = ``(σ² + λ²) / σ``; :mod:`hqp_bench.qp.damping`). Returns (rank, the
    largest fraction ``λ² / (σ² + λ²)`` of a step withheld). Scratch: W (m x p), V (p x p),
    σ (p)."""
    m, p = B.shape
    W = _mat(S, 0, m, p)
    V = _mat(S, m * p, p, p)
    sig = _vec(S, m * p + p * p, p)
    smax = _jacobi_sigma(B, W, V, sig)
    tol = rank_tol * max(1.0, smax)
    a = 0
    b = 0
    part = 0.0
    for j in range(p):
        if sig[j] > tol:
            _copy(FV[:, a], V[:, j])
            lam2 = _damping_square(sig[j], smax, damping, band)
            fs[a] = sig[j]
            if lam2 > 0.0:
                fs[a] = (sig[j] * sig[j] + lam2) / sig[j]
                part = max(part, lam2 / (sig[j] * sig[j] + lam2))
            for r in range(m):
                FU[a, r] = W[r, j] / sig[j]
            a += 1
        else:
            _copy(FN[:, b], V[:, j])
            b += 1
    return a, part


@njit(cache=True, _nrt=False)
def _dot4(a, b, j0, j1):
    """``sum(a[j0:j1] * b[j0:j1])`` in four interleaved partial sums (independent chains of
    additions, so the processor need not wait on each one; a fixed order, so the same bits on
    every machine)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    t = j0
    while t + 3 < j1:
        s0 += a[t] * b[t]
        s1 += a[t + 1] * b[t + 1]
        s2 += a[t + 2] * b[t + 2]
        s3 += a[t + 3] * b[t + 3]
        t += 4
    while t < j1:
        s0 += a[t] * b[t]
        t += 1
    return (s0 + s1) + (s2 + s3)


@njit(cache=True, _nrt=False)
def _householder_row(M, j, Vt):
    """Step j of the Householder QR of ``Mᵀ`` (p x k), done on the rows of M (k x p, each
    contiguous): the reflector ``H_j = I - 2 v vᵀ / vᵀv`` that zeroes ``M[j, j + 1:]``
    (LAPACK's sign: ``R_jj = -sign(M_jj) ||M[j, j:]||``), ``v`` into ``Vt[j]`` (0 before j),
    applied to the rows j.. of M; returns ``R_jj`` (0: the row is zero, nothing done)."""
    k, p = M.shape
    mj = M[j]
    nx = np.sqrt(_dot4(mj, mj, j, p))
    if nx == 0.0:
        return 0.0
    alpha = -nx if mj[j] >= 0.0 else nx
    v = Vt[j]
    for i in range(j):
        v[i] = 0.0
    for i in range(j, p):
        v[i] = mj[i]
    v[j] -= alpha
    tau = 1.0 / (nx * nx - alpha * mj[j])  # 2 / vᵀv: vᵀv = 2 (||x||² - α x_j), no cancellation
    for c in range(j + 1, k):
        mc = M[c]
        f = tau * _dot4(v, mc, j, p)
        for i in range(j, p):
            mc[i] -= f * v[i]
    for i in range(j + 1, p):
        mj[i] = 0.0
    mj[j] = alpha
    return alpha


@njit(cache=True, _nrt=False)
def _wide_qr(B, rank_tol, floor, S, SI, FV, fs, FU, FN):
    """The pivoted Householder QR of a wide ``Bᵀ`` (B m x p, m <= 7 <= p), done on B's rows
    (Bᵀ's columns): True when it proves B of full rank m, as :func:`_qr_factor` proves it (the
    Faddeev-Kublanovskaya bound holds for R's m <= 7 columns whatever p; with ``floor`` > 0
    also ``1 / ||R⁻¹||_F >= floor``, no direction damped), the factors then in
    :func:`_min_norm_factor`'s buffers with the null space implicit: null(B) = columns m..p-1 of
    ``Q = H_0 ... H_{m-1}``, the Householder vectors the rows ``FN[:m]`` (0 before the diagonal;
    :func:`_null_apply` narrows a basis by them). No p x p matrix is formed: for a 6 x 56
    level the Jacobi SVD of B and the product with its explicit null space took 0.7 ms.
    Scratch: B's copy (m x p), R⁻¹ (m x m), Q₁ᵀ (m x p); the pivots (m ints)."""
    m, p = B.shape
    M = _mat(S, 0, m, p)
    w = m * p
    _copy2(M, B)
    perm = _vec(SI, 0, m)
    for j in range(m):
        perm[j] = j
    full = True
    for j in range(m):
        best = j
        bn = -1.0
        for c in range(j, m):
            acc = _dot4(M[c], M[c], j, p)
            if acc > bn:
                bn = acc
                best = c
        if best != j:
            for i in range(p):
                tmp = M[j, i]
                M[j, i] = M[best, i]
                M[best, i] = tmp
            tp = perm[j]
            perm[j] = perm[best]
            perm[best] = tp
        if _householder_row(M, j, FN) == 0.0:
            full = False
            break
    # R[i, c] = M[c, i] (i <= c)
    if full and abs(M[m - 1, m - 1]) > 1e3 * rank_tol * max(1.0, abs(M[0, 0])):
        X = _mat(S, w, m, m)  # R⁻¹ (upper triangular) by back substitution
        _zero2(X)
        for c in range(m):
            for i in range(c, -1, -1):
                acc = 1.0 if i == c else 0.0
                for t in range(i + 1, c + 1):
                    acc -= M[t, i] * X[t, c]
                X[i, c] = acc / M[i, i]
        fro = 0.0
        for i in range(m):
            for c in range(i, m):
                fro += X[i, c] * X[i, c]
        if not (floor > 0.0 and fro * floor * floor > 1.0):
            # Bᵀ[:, perm] = Q R: y = Q₁ R⁻ᵀ r[perm], Q₁ = the first m columns of Q, as
            # rows of Qt, by H_t applied to columns t.. (H_t e_j = e_j for t > j)
            Qt = _mat(S, w + m * m, m, p)
            _zero2(Qt)
            for t in range(m - 1, -1, -1):
                v = FN[t]
                tau = 2.0 / _dot4(v, v, t, p)
                Qt[t, t] = 1.0
                for j in range(t, m):
                    qj = Qt[j]
                    f = tau * _dot4(v, qj, t, p)
                    for i in range(t, p):
                        qj[i] -= f * v[i]
            for j in range(m):
                fs[j] = 1.0
                for i in range(p):
                    FV[i, j] = Qt[j, i]
                for c in range(m):
                    FU[j, perm[c]] = X[c, j]
            return True
    return False


@_declared(_M, _I, _MC, _I, _S)
def _null_apply(Z, p, FN, r, S):
    """``Z[:, :p - r]`` = ``Z[:, :p]`` times columns r..p-1 of ``Q = H_0 ... H_{r-1}``, the
    reflectors of :func:`_wide_qr` (their vectors the rows ``FN[:r]``), in place:
    ``Q = I - V T Vᵀ``
    (LAPACK's compact WY form, ``dlarft``), so each row ``z`` of Z becomes ``z - ((z V) T) Vᵀ``,
    about ``2 n p r`` multiply-adds (against ``n p (p - r)`` for the product with an explicit
    basis). Four rows at a time: four independent sums share each load of V (one row at a
    time took twice as long at n = 56, each sum waiting on the one before). Scratch: T (r x
    r), ``z V`` and ``z V T`` of four rows (4 r each)."""
    n = Z.shape[0]
    if r == 0:
        return
    Vt = FN[:r]
    T = _mat(S, 0, r, r)
    w = r * r
    zv = _vec(S, w, 4 * r)
    w += 4 * r
    y = _vec(S, w, 4 * r)
    _zero2(T)
    for j in range(r):  # T[:j, j] = -τ_j T[:j, :j] V[:, :j]ᵀ v_j, T[j, j] = τ_j
        tau = 2.0 / _dot4(Vt[j], Vt[j], j, p)
        for a in range(j):
            zv[a] = _dot4(Vt[a], Vt[j], j, p)
        for a in range(j):
            acc = 0.0
            for b in range(a, j):
                acc += T[a, b] * zv[b]
            T[a, j] = -tau * acc
        T[j, j] = tau
    for i in range(0, n, 4):
        nb = min(4, n - i)  # rows i..i+nb-1; a short block repeats row i, not written back
        z0 = Z[i]
        z1 = Z[i + 1] if nb > 1 else z0
        z2 = Z[i + 2] if nb > 2 else z0
        z3 = Z[i + 3] if nb > 3 else z0
        for j in range(r):  # zv = z V
            vj = Vt[j]
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for t in range(j, p):
                v = vj[t]
                a0 += z0[t] * v
                a1 += z1[t] * v
                a2 += z2[t] * v
                a3 += z3[t] * v
            zv[4 * j] = a0
            zv[4 * j + 1] = a1
            zv[4 * j + 2] = a2
            zv[4 * j + 3] = a3
        for j in range(r):  # y = zv T
            c0 = 0.0
            c1 = 0.0
            c2 = 0.0
            c3 = 0.0
            for a in range(j + 1):
                tt = T[a, j]
                c0 += zv[4 * a] * tt
                c1 += zv[4 * a + 1] * tt
                c2 += zv[4 * a + 2] * tt
                c3 += zv[4 * a + 3] * tt
            y[4 * j] = c0
            y[4 * j + 1] = c1
            y[4 * j + 2] = c2
            y[4 * j + 3] = c3
        for t in range(r, p):  # z -= y Vᵀ from column r on (the rest is dropped), r left
            s0 = z0[t]
            s1 = z1[t]
            s2 = z2[t]
            s3 = z3[t]
            for j in range(r):
                v = Vt[j, t]
                s0 -= y[4 * j] * v
                s1 -= y[4 * j + 1] * v
                s2 -= y[4 * j + 2] * v
                s3 -= y[4 * j + 3] * v
            c = t - r
            z0[c] = s0
            if nb > 1:
                z1[c] = s1
            if nb > 2:
                z2[c] = s2
            if nb > 3:
                z3[c] = s3


@_called_at(types.Tuple((_I, _B, _F)), _MC, _F, _F, _F, _S, _SI, _MC, _VC, _MC, _MC)
def _min_norm_factor(B, rank_tol, damping, band, S, SI, FV, fs, FU, FN):
    """The minimum-norm factors of B (m x p), returning (its rank r, implicit, the largest
    fraction of a step the damping withheld): with ``Vr = FV[:, :r]``, ``sr = fs[:r]``, ``Urt =
    FU[:r]`` (FV, FN (p, p), fs (p,), FU (p, m) given by the caller), y = Vr @ ((Urt @ rhs) /
    sr), and null(B) = ``FN[:, :p - r]``, or, when implicit, the reflectors of
    :func:`_wide_qr` in ``FN[:r]`` (:func:`_null_apply`).

    As the reference (``HierarchicalQP._factorise``): up to 7 rows and columns, a pivoted QR
    when it proves full rank (:func:`_qr_factor`); otherwise the rank is the SVD's,
    ``σ > rank_tol max(1, σ_max)``, by the Jacobi SVD (the reference takes LAPACK's; same
    rank test, same solution up to rounding). A wide B of more than 7 columns (a level's rows
    in a large null space) by :func:`_wide_qr`, else by the SVD of its transpose. With ``damping`` (``Λ²``) > 0 each kept
    direction's step is damped near a rank loss (:func:`_svd_factor`), except where the QR
    proves ``σ_min >= ε = band max(1, ||B||_F)`` (:mod:`hqp_bench.qp.damping`). The damped
    factors are taken here too, so that the level's code links none of the factorisations:
    each is built once, in this function's library. Scratch: W (m x p), V (p x p), σ (p)."""
    m, p = B.shape
    if m == 0 or p == 0:
        _eye(FN[:, :p])
        return 0, False, 0.0
    floor = band * max(1.0, _frobenius(B)) if damping > 0.0 else 0.0
    wide = m <= p and p > 7
    if max(m, p) <= 7:
        ok, k = _qr_factor(B, rank_tol, floor, S, SI, FV, fs, FU, FN)
        if ok:
            return k, False, 0.0
    elif wide and m <= 7:
        if _wide_qr(B, rank_tol, floor, S, SI, FV, fs, FU, FN):
            return m, True, 0.0
    if not wide:
        rank, part = _svd_factor(B, rank_tol, damping, band, S, FV, fs, FU, FN)
        return rank, False, part
    # wide: the SVD of Bᵀ (m columns, not p: its left singular vectors are B's right ones),
    # by the same code, then null(B) implicit as the QR's: that of the kept right singular
    # vectors, by the QR of those orthonormal vectors (their reflectors the rows FN[:r])
    Bt = _mat(S, 0, p, m)
    for i in range(p):
        for j in range(m):
            Bt[i, j] = B[j, i]
    w = p * m
    Vb = _mat(S, w, m, m)
    w += m * m
    Ub = _mat(S, w, m, p)
    w += m * p
    Nb = _mat(S, w, m, m)
    w += m * m
    rank, part = _svd_factor(Bt, rank_tol, damping, band, _rest(S, w), Vb, fs, Ub, Nb)
    for a in range(rank):
        for i in range(p):
            FV[i, a] = Ub[a, i]
        for r in range(m):
            FU[a, r] = Vb[r, a]
    kept = Ub[:rank]
    for j in range(rank):
        _householder_row(kept, j, FN)
    return rank, True, part


_min_norm_factor_at = _at("_min_norm_factor")  # by address (_at)


@_declared(_MC, _VC, _F, _S, _VC)
def _lstsq(K, rhs, rcond, S, out):
    """``out`` = the minimum-norm least squares solution of ``K out = rhs``
    (numpy.linalg.lstsq's answer: singular values below ``rcond σ_max`` dropped), by the
    Jacobi SVD; only for a singular KKT system. Scratch: W, V (p x p each), σ (p)."""
    m, p = K.shape
    W = _mat(S, 0, m, p)
    V = _mat(S, m * p, p, p)
    sig = _vec(S, m * p + p * p, p)
    smax = _jacobi_sigma(K, W, V, sig)
    _zero(out)
    for j in range(p):
        if sig[j] > rcond * smax:
            c = 0.0
            for r in range(m):
                c += W[r, j] * rhs[r]
            c /= sig[j] * sig[j]
            for i in range(p):
                out[i] += V[i, j] * c


@_declared(_M, _V, _M, _V, _S, _V)
def _factor_solve(Vr, sr, Urt, r, S, out):
    """``out = Vr @ ((Urt @ r) / sr)``. Scratch: the rank's floats."""
    z = _vec(S, 0, sr.shape[0])
    _mv(Urt, r, z)
    for i in range(z.shape[0]):
        z[i] /= sr[i]
    _mv(Vr, z, out)


@_declared(_MC, _VC, _MC, _VC)
def _lu_solve(K, rhs, a, b):
    """Gaussian elimination with partial pivoting (LAPACK dgesv's algorithm) of ``K x = rhs``
    in the copies ``a`` (n x n) and ``b`` (n,), the solution left in ``b``; False when a pivot
    is exactly zero (dgesv's info > 0)."""
    n = K.shape[0]
    _copy2(a, K)
    _copy(b, rhs)
    for c in range(n):
        piv = c
        best = abs(a[c, c])
        for r in range(c + 1, n):
            v = abs(a[r, c])
            if v > best:
                best = v
                piv = r
        if best == 0.0:
            return False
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
    return True


# ------------------------------------------------------------------ the level QP


@njit(cache=True, _nrt=False)
def _cholesky(A, L):
    """``L`` lower triangular with ``L Lᵀ = A`` (A symmetric positive definite; only its lower
    triangle is read). Returns False at a pivot that is not positive."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True
