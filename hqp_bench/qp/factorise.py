"""The reference core's factorisations: minimum-norm least squares and null spaces of the
levels' rows in the free directions left (a pivoted QR when it proves full rank, the SVD at
or near a rank loss, damped near a rank loss when the cascade is damped).

:class:`Factorisations` is a part of :class:`~hqp_bench.qp.reference.ReferenceCore` (it reads
the core's ``rank_tol``, ``_eye`` and ``_no_freedom``).
"""

from __future__ import annotations

import numpy as np

from scipy.linalg.lapack import dgeqp3 as _geqp3
from scipy.linalg.lapack import dgesdd as _gesdd
from scipy.linalg.lapack import dorgqr as _orgqr
from scipy.linalg.lapack import dtrtrs as _trtrs

from hqp_bench.qp.damping import damping_squares, withheld


class MinNormFactor:
    """A factorised ``B`` (see :meth:`Factorisations._factorise`): ``solve(r)`` is the
    minimum-norm least-squares solution of ``B y = r``, ``null`` an orthonormal basis of null(B).
    Kept so that cascades sharing a level and its null space factorise it once per tick."""

    __slots__ = ("kind", "data", "null", "withheld")

    def __init__(self, kind: str, data: tuple, null: np.ndarray, withheld: float = 0.0) -> None:
        self.kind, self.data, self.null, self.withheld = kind, data, null, withheld

    def solve(self, r: np.ndarray) -> np.ndarray:
        kind = self.kind
        if kind == "wide":
            qr, perm, Q1 = self.data
            z, info = _trtrs(qr, r[perm], lower=0, trans=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"triangular solve failed (info={info})")
            return Q1 @ z
        if kind == "tall":
            qr, perm, Qt = self.data
            z, info = _trtrs(qr, Qt @ r, lower=0, trans=0)
            if info != 0:
                raise np.linalg.LinAlgError(f"triangular solve failed (info={info})")
            y = np.empty(z.shape[0])
            y[perm] = z
            return y
        if kind == "svd":
            Ut, s, V = self.data
            return V @ ((Ut @ r) / s)
        return np.zeros(self.data[0])



class Factorisations:
    """The factorisations of :class:`~hqp_bench.qp.reference.ReferenceCore` (a part of it)."""

    rank_tol: float
    _eye: np.ndarray
    _no_freedom: np.ndarray

    def _factor_in(self, A: np.ndarray, Z: np.ndarray, cache: dict | None, damping: float = 0.0,
                   band: float = 0.0) -> tuple["MinNormFactor", np.ndarray]:
        """The factorisation of ``A Z`` and the null-space basis ``Z null(A Z)`` after it.

        With a ``cache`` (the states of one :meth:`~hqp_bench.qp.reference.ReferenceCore.begin` with ``share_factorisations``) both
        are kept under the identity of ``A`` and ``Z``: a level whose rows and entering null
        space are the very same arrays in several cascades of one tick (a blended level and
        its plain twin, whose bounds differ but not their rows) is factorised once, and the
        identical null space it leaves lets the levels below share too. The entry holds
        references to both arrays, so their ids cannot be reused while it lives; the arrays
        must not be modified in place meanwhile (the contract of ``share_factorisations``).
        ``damping`` > 0: the damped factors (:meth:`_factorise`); a cache belongs to one cascade
        root, whose damping is fixed.
        """
        key = (id(A), id(Z))
        if cache is not None:
            hit = cache.get(key)
            if hit is not None:
                return hit[2], hit[3]
        full = Z is self._eye
        f = self._factorise(A if full else A @ Z, damping, band)
        null = f.null
        if null.shape[1] == 0:
            Z_new = self._no_freedom
        else:
            Z_new = null if full else Z @ null
        if cache is not None:
            cache[key] = (A, Z, f, Z_new)
        return f, Z_new

    def _factorise(self, B: np.ndarray, damping: float = 0.0,
                   band: float = 0.0) -> "MinNormFactor":
        """A factorisation of ``B`` that gives min-norm least-squares solutions and null(B).

        A column-pivoted QR (LAPACK dgeqp3) answers when it proves ``B`` well conditioned: with
        pivoting, ``σ_min >= |R_kk| / 43`` and ``σ_max <= 5.3 |R_11|`` for k <= 7 rows
        (Faddeev-Kublanovskaya bound), so ``|R_kk| > 1e3 rank_tol max(1, |R_11|)`` implies the
        SVD rank test ``σ_min > rank_tol max(1, σ_max)`` passes too. Otherwise, near or at a
        rank loss, the SVD decides the rank. Both give the same solution and null space up to
        rounding.

        ``damping`` > 0 (``Λ²``): always the SVD, each row-space direction's step damped to
        ``σ / (σ² + λ²)`` (:func:`~hqp_bench.qp.damping.damping_squares`); null(B) as above.
        """
        m, p = B.shape
        if m == 0 or p == 0:
            return MinNormFactor("empty", (p,), np.eye(p))
        if max(m, p) <= 7 and damping <= 0.0:
            wide = m <= p
            qr, jpvt, tau, _, info = _geqp3(B.T if wide else B)
            d = np.abs(qr.diagonal())
            if info == 0 and d[-1] > 1e3 * self.rank_tol * max(1.0, d[0]):
                if wide:  # B[jpvt] = Rᵀ Qᵀ: y = Q₁ R⁻ᵀ r[jpvt], null(B) = Q₂
                    a = np.zeros((p, p), order="F")
                    a[:, :m] = qr
                    Q, _, info = _orgqr(a, tau)
                    if info == 0:
                        return MinNormFactor("wide", (qr, jpvt - 1, Q[:, :m]), Q[:, m:])
                else:  # tall, full column rank: B[:, jpvt] = Q R, y[jpvt] = R⁻¹ Qᵀ r
                    Q, _, info = _orgqr(qr, tau)
                    if info == 0:
                        return MinNormFactor("tall", (qr, jpvt - 1, Q.T), np.zeros((p, 0)))
        U, s, Vt, rank = self._svd(B, full=True)
        sr, part = s[:rank], 0.0
        if damping > 0.0:
            lam2 = damping_squares(sr, damping, band)
            if lam2.any():
                part = withheld(sr, lam2)
                sr = (sr * sr + lam2) / sr  # y = V (Uᵀ r / sr) = V diag(σ / (σ² + λ²)) Uᵀ r
        return MinNormFactor("svd", (U[:, :rank].T, sr, Vt[:rank].T), Vt[rank:].T, part)

    def _svd(self, B: np.ndarray, full: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``U, σ, Vᵀ`` of ``B`` (``full``: square U and Vᵀ) and its rank ``σ > rank_tol
        max(1, σ_max)``. LAPACK's divide-and-conquer SVD called directly (what numpy.linalg.svd
        calls, without its ~8 µs of wrapper overhead); numpy only if LAPACK reports a problem."""
        U, s, Vt, info = _gesdd(B, compute_uv=1, full_matrices=int(full))
        if info != 0:
            U, s, Vt = np.linalg.svd(B, full_matrices=full)
        tol = self.rank_tol * max(1.0, s[0] if s.size else 0.0)
        return U, s, Vt, int(np.count_nonzero(s > tol))

