"""The reference core's level QP: one level of the cascade as a small QP over the free
directions and the slacks of its inequality rows, answered by an exact primal active-set step
(:meth:`LevelQP._polish`) when it settles, else by the QP backends (:class:`BackendChain`: the
main backend warm, then cold, then the exact fallback backend; a level with no inequality rows
of its own the exact fallback first), whose answer the active-set step then makes exact on its
active set.

:class:`LevelQP` is a part of :class:`~hqp_bench.qp.reference.ReferenceCore` (it reads the
core's tolerances, backends and ``_eye``).
"""

from __future__ import annotations

import numpy as np

from scipy.linalg.lapack import dgesv as _gesv

from hqp_bench.arrays import all_finite, clip_into
from hqp_bench.qp.backends import BIG_BOUND as _BIG  # an infinite bound, for the QP backends
from hqp_bench.qp.backends import QPBackend, QPResult
from hqp_bench.qp.damping import damping_squares, withheld
from hqp_bench.qp.problem import HQPStatus


class BackendChain:
    """The QP backends a level QP the active-set step did not settle goes to, in order: the
    ``main`` backend warm-started (``warm``), the same cold, then the exact ``fallback``
    (None: none); the first answer that reports success wins. ``n_fallback`` counts the
    level QPs the fallback answered."""

    def __init__(self, main: QPBackend, fallback: QPBackend | None, warm: bool) -> None:
        self.main, self.fallback, self.warm = main, fallback, warm
        self.n_fallback = 0

    def solve(self, key: tuple, H: np.ndarray, g: np.ndarray, G: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> QPResult:
        res = self.main.solve(key, H, g, G, lo, hi, warm=self.warm)
        if not res.ok:
            res = self.main.solve(key, H, g, G, lo, hi, warm=False)
        if not res.ok and self.fallback is not None:
            # An iterative solver can stall on a nearly degenerate feasible set (a 1-D
            # interval of width 1e-5 made proxsuite hit max_iter); an active-set one cannot.
            alt = self.fallback.solve(key, H, g, G, lo, hi, warm=False)
            if alt.ok:
                res = alt
                self.n_fallback += 1
        return res

    def exact(self, key: tuple, H: np.ndarray, g: np.ndarray, G: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> QPResult | None:
        """The exact fallback's answer (finite, successful), or None."""
        if self.fallback is None:
            return None
        alt = self.fallback.solve(key, H, g, G, lo, hi, warm=False)
        if alt.ok and np.all(np.isfinite(alt.x)):
            self.n_fallback += 1
            return alt
        return None


class LevelQP:
    """The level QP of :class:`~hqp_bench.qp.reference.ReferenceCore` (a part of it)."""

    backends: BackendChain
    polish: bool
    feas_tol: float
    eps_reg: float
    relax_tol: float
    _eye: np.ndarray

    def _solve_level_qp(self, k: tuple, x_p: np.ndarray, Z: np.ndarray,
                        Ae: np.ndarray, be: np.ndarray,
                        Ai: np.ndarray, li: np.ndarray, ui: np.ndarray,
                        C: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray,
                        y_guess: np.ndarray | None = None, min_norm: bool = False,
                        damping: tuple[float, float] = (0.0, 0.0)
                        ) -> tuple[np.ndarray, QPResult] | None:
        """One level as a QP in ``v = (y, s)``; returns (x, backend result).

        min ½||Ae Z y - re||² + ½ Σ λ_i² (v_iᵀ y)² + ½||s||² + ½ eps ||y||²
        s.t. li - Ai x_p <= Ai Z y + s <= ui - Ai x_p        (the level's inequality rows)
             c_lo - C x_p <= C Z y <= c_hi - C x_p            (inherited inequalities)

        The damping term (``damping = (Λ², band)``; none when ``Λ² = 0``) is that of the closed
        form (:mod:`hqp_bench.qp.damping`, from the SVD of ``Ae Z``), as extra objective rows
        ``λ_i v_iᵀ y``; the rows pinned afterwards are the level's own.
        """
        p = Z.shape[1]
        mi = Ai.shape[0]
        full = Z is self._eye  # nothing eliminated yet: skip the products with Z = I
        Be = Ae if full else Ae @ Z
        re = be - Ae @ x_p
        # Inherited rows that no free direction reaches are already satisfied by x_p.
        m_c = C.shape[0]
        if m_c:
            CZ = C if full else C @ Z
            reach = np.abs(CZ).max(axis=1, initial=0.0) > 1e-12
            if reach.all():
                Cr, cl, cu = C, c_lo, c_hi
            else:
                CZ, Cr, cl, cu = CZ[reach], C[reach], c_lo[reach], c_hi[reach]
            cx = Cr @ x_p
            # Relax by the feasibility tolerance: a higher level's optimum often sits on a vertex
            # of these rows, and rounding must not make the remaining interval empty.
            slack = self.relax_tol * (1.0 + np.abs(cx))
            cl, cu = cl - cx - slack, cu - cx + slack
            m_c = CZ.shape[0]
        else:
            reach = np.zeros(0, dtype=bool)
            CZ = np.zeros((0, p))
            cl = cu = np.zeros(0)
        if mi:
            G = np.zeros((mi + m_c, p + mi))
            G[:mi, :p] = Ai if full else Ai @ Z
            G[:mi, p:] = np.eye(mi)
            G[mi:, :p] = CZ
            ax = Ai @ x_p
            lo_all = np.concatenate([li - ax, cl])
            hi_all = np.concatenate([ui - ax, cu])
        else:  # an equality level under inherited rows: no slack variables
            G, lo_all, hi_all = CZ, cl, cu
        clip_into(lo_all, -_BIG, _BIG, out=lo_all)
        clip_into(hi_all, -_BIG, _BIG, out=hi_all)
        key = (*k, p + mi, mi + m_c)
        if min_norm:
            E, e = np.eye(p), np.zeros(p)  # the minimum-norm problem: min ||y||² itself
        elif mi:
            E = np.zeros((Be.shape[0] + mi, p + mi))
            E[: Be.shape[0], :p] = Be
            E[Be.shape[0]:, p:] = np.eye(mi)
            e = np.concatenate([re, np.zeros(mi)])
        else:
            E, e = Be, re
        damp_rows, part = self._damping_rows(Be, *damping) if not min_norm else (None, 0.0)
        if damp_rows is not None:
            extra = np.zeros((damp_rows.shape[0], E.shape[1]))
            extra[:, :p] = damp_rows
            E, e = np.vstack([E, extra]), np.concatenate([e, np.zeros(damp_rows.shape[0])])
        lo_x = lo_all.copy()  # the exact (unrelaxed) bounds
        hi_x = hi_all.copy()
        if m_c:
            lo_x[mi:] += slack
            hi_x[mi:] -= slack

        def backend_problem() -> tuple[np.ndarray, np.ndarray]:
            """H, g of the regularised QP for the iterative backend (built only if needed)."""
            H = np.zeros((p + mi, p + mi))
            HB = Be.T @ Be
            eps = 1.0 if min_norm else self.eps_reg * max(1.0, float(np.trace(HB)) / max(p, 1))
            H[:p, :p] = HB + eps * np.eye(p)
            if damp_rows is not None:
                H[:p, :p] += damp_rows.T @ damp_rows
            H[p:, p:] = np.eye(mi)
            g = np.zeros(p + mi)
            g[:p] = -Be.T @ re
            return H, g

        polished = None
        res = QPResult(None, False, "not run", backend=False)
        if self.polish:
            # First an exact primal active-set solve started from the unconstrained optimum
            # (the rows it violates are the first active set): on most ticks it settles in one
            # or two steps and no iterative QP is needed at all.
            v0 = np.zeros(p + mi)
            if y_guess is not None:
                v0[:p] = y_guess
            if mi:
                r = G[:mi, :p] @ v0[:p]
                v0[p:] = np.minimum(np.maximum(r, lo_all[:mi]), hi_all[:mi]) - r
            polished = self._polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v0, cold=True)
            if polished is not None:
                res = QPResult(polished[0], True, "", backend=False)
        if polished is None:
            H, g = backend_problem()
            # A level with no inequality rows of its own (only inherited ones) goes to the
            # exact dual active-set backend first, as the compiled core's level QP goes to its
            # own (kernels/dual_qp.py): tens of active rows at n = 28-56, where the iterative
            # backend took 10 s a solve (proxsuite, n = 56, 5 levels; 40 ms this way)
            exact = self.backends.exact(key, H, g, G, lo_all, hi_all) if mi == 0 else None
            res = exact if exact is not None else self.backends.solve(key, H, g, G, lo_all, hi_all)
            if not res.ok:
                return None if res.x is None else (x_p + Z @ res.x[:p], res)
            v = res.x
            if not np.all(np.isfinite(v)):
                return (x_p, QPResult(None, False, "non-finite solution"))
            if self.polish:
                # Exact answer on the active set the QP found (without the regularisation).
                polished = self._polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v)
                if polished is None:
                    # The iterative answer was too rough to name the active set: take the
                    # exact solver's active set instead.
                    alt = self.backends.exact(key, H, g, G, lo_all, hi_all)
                    if alt is not None:
                        v = alt.x
                        polished = self._polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v)
        if polished is not None:
            v, strong = polished
            # Rows with a non-zero multiplier stay active on the whole optimal set: pin them
            # (as equalities) so lower levels do not see a degenerate sliver of inequalities.
            if strong.any():
                idx = np.flatnonzero(strong)
                own = idx[idx < mi]
                inh = idx[idx >= mi] - mi
                rows = [Ai[own]] if own.size else []
                if inh.size:
                    rows.append(C[reach][inh])
                if rows:
                    res = QPResult(res.x, True, "", np.vstack(rows), backend=res.backend)
        res.withheld = part
        return x_p + Z @ v[:p], res

    def _damping_rows(self, Be: np.ndarray, damping: float,
                      band: float) -> tuple[np.ndarray | None, float]:
        """The damping of a level ``Be y ≈ re`` as objective rows ``λ_i v_iᵀ`` (None when no
        singular value of ``Be`` is damped) and the fraction of the exact step it withholds."""
        if damping <= 0.0 or Be.shape[0] == 0 or Be.shape[1] == 0:
            return None, 0.0
        _, s, Vt, rank = self._svd(Be, full=False)
        lam2 = damping_squares(s[:rank], damping, band)
        damped = lam2 > 0.0
        if not damped.any():
            return None, 0.0
        return np.sqrt(lam2[damped])[:, None] * Vt[:rank][damped], withheld(s[:rank], lam2)

    def _polish(self, E: np.ndarray, e: np.ndarray, G: np.ndarray, lo: np.ndarray,
                hi: np.ndarray, lo_relaxed: np.ndarray, hi_relaxed: np.ndarray,
                v: np.ndarray, max_iter: int = 25, cold: bool = False
                ) -> tuple[np.ndarray, np.ndarray] | None:
        """Exact ``min ||E v - e||`` s.t. ``lo <= G v <= hi``, by primal active-set steps from ``v``.

        The rows active at ``v`` (a QP's answer) are the first active set; from an unconstrained
        point (``cold``) only its most violated row is, and the others are added one by one. Each step solves the
        equality-constrained problem with those rows through its KKT system (one small linear
        solve gives the point and the multipliers; a 1e-12 relative proximal term keeps it
        regular in directions the objective leaves flat, which only picks a point of the same
        optimal face); then it adds the most violated row, or drops the row whose multiplier
        has the wrong sign, until the KKT conditions hold. Returns ``(v, strong)`` — ``strong``
        marks rows with a non-zero multiplier, active on the *whole* optimal set
        (complementary slackness) — or None when the steps do not settle.
        """
        nv = E.shape[1]
        EtE = E.T @ E
        Ete = E.T @ e
        delta = 1e-12 * max(1.0, float(np.add.reduce(EtE.diagonal())) / max(nv, 1))
        EtE.flat[:: nv + 1] += delta
        gv = G @ v
        tol = 1e-5 * (1.0 + np.abs(gv))
        at_lo = gv - lo_relaxed <= tol
        at_hi = (hi_relaxed - gv <= tol) & ~at_lo
        last = -1  # the row added last: an inconsistency is resolved by dropping another one
        if cold and (at_lo | at_hi).sum() > 1:
            depth = np.maximum(lo_relaxed - gv, gv - hi_relaxed)
            depth[~(at_lo | at_hi)] = -np.inf
            last = int(np.argmax(depth))
            keep_lo, keep_hi = at_lo[last], at_hi[last]
            at_lo[:] = False
            at_hi[:] = False
            at_lo[last], at_hi[last] = keep_lo, keep_hi
        scale = 1.0 + float(np.abs(Ete).max(initial=0.0))
        for _ in range(max_iter):
            active = at_lo | at_hi
            idx = active.nonzero()[0]
            k = idx.size
            target = np.where(at_lo, lo, hi)[idx]
            GA = G[idx]
            K = np.zeros((nv + k, nv + k))
            K[:nv, :nv] = EtE
            K[:nv, nv:] = GA.T
            K[nv:, :nv] = GA
            rhs = np.concatenate([Ete, target])
            # LAPACK's LU solve called directly (numpy.linalg.solve's routine, without its
            # wrapper); least squares when K is singular or the answer is absurdly large.
            _, _, sol, info = _gesv(K, rhs)
            if info != 0 or not (all_finite(sol) and np.abs(sol).max() <= 1e12 * scale):
                sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            v_new, mu = sol[:nv], sol[nv:]
            if k:
                res = np.abs(GA @ v_new - target)
                if (res > self.feas_tol * (1.0 + np.abs(target))).any():
                    # dependent, inconsistent active rows: drop the worst one but the newest
                    res[idx == last] = -1.0
                    worst = idx[int(np.argmax(res))]
                    at_lo[worst] = at_hi[worst] = False
                    continue
            gn = G @ v_new
            ftol = 1e-9 * (1.0 + np.abs(gn))  # accept only (near-)exact feasibility
            viol = np.maximum(lo_relaxed - ftol - gn, gn - hi_relaxed - ftol)
            if (viol > 0).any():
                i = int(np.argmax(viol))
                if gn[i] < lo_relaxed[i]:
                    at_lo[i] = True
                else:
                    at_hi[i] = True
                last = i
                continue
            if not k:
                return v_new, active
            # stationarity: EᵀE v - Eᵀe + GAᵀ mu = 0, i.e. grad = GAᵀ λ with λ = -mu; a
            # lower-bound row needs λ >= 0, an upper-bound row λ <= 0.
            lam = -mu
            ltol = 1e-9 * scale
            wrong = np.where(at_lo[idx], -lam, lam)
            if (wrong <= ltol).all():
                strong = np.zeros(active.shape, dtype=bool)
                strong[idx[np.abs(lam) > 1e3 * ltol]] = True
                return v_new, strong
            worst = idx[int(np.argmax(wrong))]
            at_lo[worst] = at_hi[worst] = False
        return None

    @staticmethod
    def _status_of(res: QPResult | None) -> HQPStatus:
        if res is None or res.x is None:
            return HQPStatus.NUMERICAL
        if res.reason == "max_iter":
            return HQPStatus.MAX_ITER
        if res.reason == "infeasible":
            return HQPStatus.INFEASIBLE
        return HQPStatus.NUMERICAL
