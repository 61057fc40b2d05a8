"""Strict hierarchical quadratic programming (HQP), the cascade of Kim et al. eqs. (5) and (8).

Pure numpy plus a QP backend (proxsuite by default); nothing here knows about robots. This
numpy cascade is the *reference* core (``HierarchicalQP(n, core="reference")``); the default
``core="compiled"`` runs the same algorithm in the numba kernel of
:mod:`hqp_bench.kernels.cascade` and hands back to this code what that kernel cannot settle.

A hierarchy is a list of :class:`Level` objects, highest priority first. Each level is a set
of rows ``lower <= A x <= upper`` (``lower == upper`` is an equality, ``±inf`` a one-sided
row). Level k minimises ``||w_k||²`` subject to ``lower_k <= A_k x + w_k <= upper_k`` while
every higher level i keeps its optimal slack ``w_i*`` (eq. 5/8), and the optional ``hard``
rows hold exactly in every QP. Among all lexicographic optima the minimum-norm ``x`` is
returned.

How the cascade is solved (and why it is robust):

* The optimal slack of a level is unique (it is the shortest vector between two convex sets),
  and every row whose slack is non-zero — all equality rows and every violated inequality row —
  has a *unique* value ``A_i x`` over the level's optimal set. Those rows are **pinned**: they
  are eliminated by writing ``x = x_p + Z y`` with ``Z`` an orthonormal basis of their null
  space. Lower levels are solved for ``y`` only, so pinned rows never appear as (degenerate,
  two-sided) inequality rows of a QP, which is what makes a naive cascade report false
  infeasibility. Redundant pinned rows drop out of the rank (an SVD decides it whenever a
  pivoted QR cannot prove full rank); a level with no freedom left (``Z`` has no columns) is
  not solved at all, its slack is just its residual.
* Inequality rows that are satisfied at a level's optimum are inherited by all lower levels as
  inequality constraints, together with the ``hard`` rows.
* A level made only of equality rows is first solved in closed form (minimum-norm least squares
  in the null space). If that point satisfies every inherited inequality it *is* the level's
  constrained optimum (exact). Otherwise, and for every level with inequality rows, the level is
  a small QP over ``(y, slacks of its inequality rows)``: an exact primal active-set step
  (KKT-checked, started from the unconstrained point) answers it on most ticks; when it does not
  settle, the QP backend (proxsuite, warm-started per level slot) solves it with a tiny Tikhonov
  term and the active-set step makes that answer exact on its active set. Rows with a non-zero
  multiplier are active on the whole optimal set and are pinned too.
* The final answer is the minimum-norm point of the last optimal set (:meth:`finish`).
* A QP that does not report success is re-solved cold, then by the exact quadprog backend; if
  that fails too, the solution is returned with a failure status, ``failed_level`` set and ``x``
  equal to the last point that satisfies all levels above the failing one. A failure is never
  reported as SOLVED.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scipy.linalg.lapack import dgeqp3 as _geqp3
from scipy.linalg.lapack import dgesdd as _gesdd
from scipy.linalg.lapack import dgesv as _gesv
from scipy.linalg.lapack import dorgqr as _orgqr
from scipy.linalg.lapack import dtrtrs as _trtrs

from hqp_bench.arrays import all_finite, clip_into
from hqp_bench.qp.problem import HQPSolution, HQPStatus, Level  # noqa: F401 (re-exported)
from hqp_bench.kernels import build as compiled_core
from hqp_bench.kernels.build import CORES  # noqa: F401 (re-exported)
from hqp_bench.kernels.build import load as load_core
from hqp_bench.kernels.codes import (PRM_BAND, PRM_BLEND_DAMPING, PRM_DAMPING, PRM_FEAS_TOL,
                                     PRM_HEADER, PRM_RANK_TOL, PRM_RELAX_TOL)
from hqp_bench.kernels.workspace import Workspace, hard_rows, no_hard_rows, stack
from hqp_bench.qp.backends import QPBackend, QPResult, make_backend
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping, damping_squares, withheld

from hqp_bench.qp.backends import BIG_BOUND as _BIG  # an infinite bound, for the QP backends


@dataclass
class CascadeState:
    """The cascade after some levels: ``x = x_p + Z y`` spans their lexicographic optima.

    ``x`` is the current optimum (minimum norm), ``C, c_lo, c_hi`` the inequality rows every
    lower level must respect (hard rows and satisfied inequality rows of higher levels).
    States are values: :meth:`HierarchicalQP.push` returns a new one, so a shared prefix of
    several cascades is solved once and continued from. ``factors`` is the factorisation cache
    shared by every state grown from one :meth:`HierarchicalQP.begin` with
    ``share_factorisations=True`` (None: no sharing). ``damping`` (``Λ²``) and ``band`` damp
    its equality levels near a rank loss (:mod:`hqp_bench.qp.damping`; 0: the exact cascade);
    ``withheld`` is the largest fraction of an exact step that damping withheld so far.
    """

    x: np.ndarray
    x_p: np.ndarray
    Z: np.ndarray
    C: np.ndarray
    c_lo: np.ndarray
    c_hi: np.ndarray
    levels: list[Level] = field(default_factory=list)
    freedom: list[int] = field(default_factory=list)
    n_qp: int = 0
    n_backend: int = 0
    status: HQPStatus = HQPStatus.SOLVED
    failed_level: int | None = None
    message: str = ""
    factors: dict | None = None
    damping: float = 0.0
    band: float = 0.0
    withheld: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED

    @property
    def names(self) -> list[str]:
        return [lvl.name for lvl in self.levels]

    @property
    def slacks(self) -> list[np.ndarray]:
        """Each level's slack at ``x`` (NaN from a failed level on)."""
        bad = len(self.levels) if self.failed_level is None else self.failed_level
        if not self.ok and self.failed_level is None:
            bad = 0
        return [lvl.slack(self.x) if i < bad else np.full(lvl.m, np.nan)
                for i, lvl in enumerate(self.levels)]

    def copy(self) -> "CascadeState":
        """A shallow copy (arrays shared, never modified in place; the lists copied)."""
        st = object.__new__(CascadeState)
        d = st.__dict__
        d.update(self.__dict__)
        d["levels"] = self.levels.copy()
        d["freedom"] = self.freedom.copy()
        return st

    def failed(self, status: HQPStatus, level: int | None, message: str) -> "CascadeState":
        self.status, self.failed_level, self.message = status, level, message
        return self

    def solution(self) -> HQPSolution:
        return HQPSolution(x=self.x.copy(), slacks=self.slacks, n_qp=self.n_qp,
                           status=self.status, failed_level=self.failed_level,
                           message=self.message, n_backend_qp=self.n_backend,
                           freedom=list(self.freedom))


class _MinNormFactor:
    """A factorised ``B`` (see :meth:`HierarchicalQP._factorise`): ``solve(r)`` is the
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


class HierarchicalQP:
    """Strict lexicographic solver for a list of :class:`Level` (eqs. 5 and 8).

    Keep one instance per cascade that is solved every tick: the backend keeps one warm QP
    object per level slot and problem shape.
    """

    def __init__(
        self,
        n: int,
        warm_start: bool = True,
        backend: str | QPBackend = "proxsuite",
        rank_tol: float = 1e-9,
        feas_tol: float = 1e-7,
        eps_reg: float = 1e-9,
        polish: bool = True,
        fallback: str | QPBackend | None = "quadprog",
        core: str = "compiled",
    ) -> None:
        if n <= 0:
            raise ValueError(f"HierarchicalQP: n must be positive, got {n}")
        cores = compiled_core.CORES  # through the module: hqp.CORES is only a re-export
        if core not in cores:
            raise ValueError(f"unknown HQP core {core!r}; choose one of {list(cores)}")
        self.n = int(n)
        self.core = core
        # the compiled kernel and its snapshot buffers (core="compiled"); loading it raises
        # CoreUnavailable with the cause when numba is missing or the kernel does not build
        self._kernel = load_core() if core == "compiled" else None
        self.workspace = Workspace(self.n) if core == "compiled" else None
        self.n_reference = 0  # cascades the compiled core handed to the reference (unsettled)
        self._prm = np.zeros(PRM_HEADER)  # the kernel's header (kernel_header)
        self.warm_start = bool(warm_start)
        self.backend = make_backend(backend) if isinstance(backend, str) else backend
        self.rank_tol = float(rank_tol)
        self.feas_tol = float(feas_tol)
        self.eps_reg = float(eps_reg)
        self.polish = bool(polish)
        self.relax_tol = 1e-9  # inherited rows are widened by this (relative) in a level's QP
        if isinstance(fallback, str):
            fallback = None if fallback == getattr(self.backend, "name", "") else make_backend(fallback)
        self.fallback = fallback
        self.n_fallback = 0  # level QPs the fallback backend solved after the main one failed
        self._eye = np.eye(self.n)
        self._no_freedom = np.zeros((self.n, 0))
        self._no_rows, self._no_bounds = np.zeros((0, self.n)), np.zeros(0)  # never written to

    # ------------------------------------------------------------------ public
    def solve(self, levels: list[Level], hard: Level | None = None, slot: str = "") -> HQPSolution:
        """Solve the cascade, highest priority first; ``hard`` holds in every QP.

        ``slot`` names the cascade for warm starting: cascades solved every tick under the same
        slot reuse each other's QP objects level by level.
        """
        if self._kernel is not None:
            sol = self._solve_compiled(levels, hard)
            if sol is not None:
                return sol
        state = self.begin(hard, slot)
        for lvl in levels:
            state = self.push(state, lvl, slot)
        return self.finish(state, slot).solution()

    def finish(self, state: "CascadeState", slot: str = "") -> "CascadeState":
        """Select the minimum-norm point of the lexicographic optimal set (the final answer).

        That set is ``{x_p + Z y}`` restricted by the inherited inequality rows; ``x_p`` is its
        affine part's minimum-norm point, so the answer is ``x_p`` unless an inequality cuts it
        off, in which case one QP ``min ||y||²`` over those rows decides.
        """
        if not state.ok or state.Z.shape[1] == 0:
            return state
        if self._feasible(state.C, state.c_lo, state.c_hi, state.x_p):
            st = state.copy()
            st.x = state.x_p
            return st
        empty = np.zeros((0, self.n))
        res = self._solve_level_qp((slot, "min_norm"), state.x_p, state.Z, empty, np.zeros(0),
                                   empty, np.zeros(0), np.zeros(0), state.C, state.c_lo,
                                   state.c_hi, min_norm=True)
        st = state.copy()
        st.n_backend += 1 if (res is None or res[1].backend) else 0
        if res is None or not res[1].ok:
            return st  # keep the (optimal, possibly not minimum-norm) point of the last level
        st.x = res[0]
        return st

    def begin(self, hard: Level | None = None, slot: str = "",
              share_factorisations: bool = False, damping: float = 0.0,
              band: float = 0.0) -> "CascadeState":
        """The state before any level: the hard rows eliminated (equalities) or inherited.

        With ``share_factorisations`` every state grown from this one shares a factorisation
        cache (see :meth:`_factor_in`); the caller then promises not to modify the arrays of
        the levels it pushes while those states are in use (one tick's cascades do not).
        ``damping`` > 0 (``Λ²``, with ``band``) damps the equality levels of this cascade near a
        rank loss (:mod:`hqp_bench.qp.damping`: a transition's reference and blended cascades).
        """
        n = self.n
        state = CascadeState(x=np.zeros(n), x_p=np.zeros(n), Z=self._eye, C=np.zeros((0, n)),
                             c_lo=np.zeros(0), c_hi=np.zeros(0),
                             factors={} if share_factorisations else None,
                             damping=float(damping), band=float(band))
        if hard is None:
            return state
        if hard.A.shape[1] != n:
            raise ValueError(f"hard level: A has {hard.A.shape[1]} columns, solver expects {n}")
        eq, ineq, all_eq, _ = hard.row_kinds
        if all_eq or eq.any():
            x_p, Z, ok = self._pin(state.x_p, state.Z, hard.A[eq], hard.lower[eq], exact=True)
            state.x_p, state.Z, state.x = x_p, Z, x_p.copy()
            if not ok:
                return state.failed(HQPStatus.INFEASIBLE, None, "hard equality rows are inconsistent")
        if ineq.all():
            state.C, state.c_lo, state.c_hi = hard.A, hard.lower, hard.upper
        else:
            state.C, state.c_lo, state.c_hi = hard.A[ineq], hard.lower[ineq], hard.upper[ineq]
        if state.C.shape[0] and not self._feasible(state.C, state.c_lo, state.c_hi, state.x):
            # The minimum-norm point of the hard equalities violates the hard inequalities:
            # find a feasible point first, so that an infeasible `hard` is caught here and every
            # level below starts from a point that satisfies it.
            empty = np.zeros((0, n))
            res = self._solve_level_qp((slot, -1), state.x_p, state.Z, empty, np.zeros(0), empty,
                                       np.zeros(0), np.zeros(0), state.C, state.c_lo, state.c_hi,
                                       min_norm=True)
            state.n_qp += 1
            state.n_backend += 1 if (res is None or res[1].backend) else 0
            if res is None or not res[1].ok:
                return state.failed(self._status_of(res[1] if res else None), None,
                                    "hard rows admit no solution")
            state.x = res[0]
            state.x_p = self._orthogonalise(state.x, state.Z)
        return state

    def push(self, state: "CascadeState", lvl: Level, slot: str = "") -> "CascadeState":
        """Solve one more (lower-priority) level on top of ``state``; returns a new state."""
        A = lvl.A
        if A.shape[1] != self.n:
            raise ValueError(
                f"level {lvl.name!r}: A has {A.shape[1]} columns, solver expects {self.n}")
        st = state.copy()
        k = len(st.levels)
        st.levels.append(lvl)
        if not st.ok:
            st.freedom.append(0)
            return st
        x_p, Z, C, c_lo, c_hi = st.x_p, st.Z, st.C, st.c_lo, st.c_hi
        p = Z.shape[1]
        st.freedom.append(p)
        if p == 0:
            return st
        lo, hi = lvl.lower, lvl.upper
        if lo is hi:  # an equality level (Level.equality, blended equality rows)
            is_eq = is_in = None
            all_eq, any_in = True, False
        else:
            is_eq, is_in, all_eq, any_in = lvl.row_kinds
            if not any_in and not (all_eq or is_eq.any()):
                return st  # only free rows: the optimal set does not change
        st.n_qp += 1
        if not any_in:
            # Closed form: minimum-norm least squares of the equality rows in the null space.
            Ae = A if all_eq else A[is_eq]
            r = (lo if all_eq else lo[is_eq]) - Ae @ x_p
            full = Z is self._eye  # nothing eliminated yet: skip the products with Z = I
            f, Z_new = self._factor_in(Ae, Z, st.factors if all_eq else None,
                                       st.damping, st.band)
            st.withheld = max(st.withheld, f.withheld)
            y = f.solve(r)
            x_try = x_p + (y if full else Z @ y)
            if self._feasible(C, c_lo, c_hi, x_try):
                st.x = x_try
                st.Z = Z_new
                # no freedom left: the point is the optimal set
                st.x_p = x_try if Z_new.shape[1] == 0 else self._orthogonalise(x_try, Z_new)
                return st
        elif not is_eq.any():
            # Inequality rows only: if the current optimum already satisfies them, the level's
            # optimal slack is zero there, so that point stays optimal and every row is merely
            # inherited (what the QP would conclude, without solving it).
            Ai, li, ui = A[is_in], lo[is_in], hi[is_in]
            ax = Ai @ st.x
            tol = self.feas_tol * (1.0 + np.abs(ax))
            if (ax >= li - tol).all() and (ax <= ui + tol).all():
                st.C = np.vstack([C, Ai])
                st.c_lo = np.concatenate([c_lo, li])
                st.c_hi = np.concatenate([c_hi, ui])
                return st
        # QP path (the least-squares point, when there is one, starts the active-set solve).
        y_guess = None if any_in else y
        if all_eq:  # equality rows only (under violated inherited rows): no masks needed
            empty = self._no_rows
            res = self._solve_level_qp((slot, k), x_p, Z, A, lo, empty, self._no_bounds,
                                       self._no_bounds, C, c_lo, c_hi, y_guess,
                                       damping=(st.damping, st.band))
        else:
            res = self._solve_level_qp((slot, k), x_p, Z, A[is_eq], lo[is_eq], A[is_in],
                                       lo[is_in], hi[is_in], C, c_lo, c_hi, y_guess,
                                       damping=(st.damping, st.band))
        st.n_backend += 1 if (res is None or res[1].backend) else 0
        if res is None or not res[1].ok:
            status = self._status_of(res[1] if res else None)
            return st.failed(status, k, f"level {k} ({lvl.name!r}): QP failed ({status.name})")
        x = res[0]
        st.x = x
        st.withheld = max(st.withheld, res[1].withheld)
        if all_eq:  # every row is pinned, nothing is inherited
            pin_rows = A
            satisfied = None
        else:
            # Pin equality rows and violated inequality rows; inherit satisfied inequalities.
            w = lvl.slack(x)
            violated = is_in & (np.abs(w) > self.feas_tol * (1.0 + np.abs(A @ x)))
            satisfied = is_in & ~violated
            pin_rows = A[is_eq | violated]
        if res[1].pins is not None:
            pin_rows = np.vstack([pin_rows, res[1].pins])
        if pin_rows.shape[0]:
            st.x_p, st.Z, _ = self._pin(x, Z, pin_rows, pin_rows @ x, exact=False)
        else:
            st.x_p = self._orthogonalise(x, Z)
        if satisfied is not None and satisfied.any():
            st.C = np.vstack([C, A[satisfied]])
            st.c_lo = np.concatenate([c_lo, lo[satisfied]])
            st.c_hi = np.concatenate([c_hi, hi[satisfied]])
        return st

    def kernel_header(self, damping: TransitionDamping = NO_DAMPING,
                      out: np.ndarray | None = None, blend_damping: float = 0.0) -> np.ndarray:
        """The first ``PRM_HEADER`` slots of the kernel's ``prm``: this solver's tolerances,
        the reference cascades' ``damping`` and the ``Λ²`` of the cascades of weight 1
        (``blend_damping``; into ``out`` if given)."""
        prm = np.empty(PRM_HEADER) if out is None else out
        prm[PRM_RANK_TOL] = self.rank_tol
        prm[PRM_FEAS_TOL] = self.feas_tol
        prm[PRM_RELAX_TOL] = self.relax_tol
        prm[PRM_DAMPING] = damping.lambda_max * damping.lambda_max
        prm[PRM_BAND] = damping.band
        prm[PRM_BLEND_DAMPING] = blend_damping
        return prm

    def run_compiled(self, c, src_k: int = -1, src_j: int = 0, j0: int = 0,
                     damping: TransitionDamping = NO_DAMPING,
                     blend_damping: float = 0.0) -> np.ndarray:
        """One call of the compiled kernel on the stacked cascade ``c`` (core="compiled");
        returns its info array (status, level, offset needed, hard-row QPs). ``damping``: of
        ``c`` if it is a reference cascade (:func:`~hqp_bench.kernels.workspace.stack`'s
        ``weight``), ``blend_damping``: ``Λ²`` if it is not."""
        prm = self.kernel_header(damping, self._prm, blend_damping)
        return self.workspace.run(self._kernel, c, src_k, src_j, j0, prm)

    def hard_block(self, hard: Level | None) -> tuple[np.ndarray, np.ndarray]:
        """The hard rows as the compiled kernel reads them (``[A | lower | upper]``)."""
        if hard is None:
            return no_hard_rows(self.n)
        return hard_rows(hard.A, hard.lower, hard.upper)

    def check_columns(self, levels: list[Level], hard: Level | None) -> None:
        """The column count the reference checks in begin/push, for the compiled core."""
        n = self.n
        if hard is not None and hard.A.shape[1] != n:
            raise ValueError(f"hard level: A has {hard.A.shape[1]} columns, solver expects {n}")
        for lvl in levels:
            if lvl.A.shape[1] != n:
                raise ValueError(
                    f"level {lvl.name!r}: A has {lvl.A.shape[1]} columns, solver expects {n}")

    def _solve_compiled(self, levels: list[Level], hard: Level | None) -> HQPSolution | None:
        """The cascade in one kernel call; None when the kernel does not settle it (the
        reference then solves it, with the QP backend for the level in question)."""
        self.check_columns(levels, hard)
        c = stack(levels, self.hard_block(hard), self.n, 0)
        info = self.run_compiled(c)
        if info[0] != 0:
            self.n_reference += 1
            return None
        x = c.x.copy()
        return HQPSolution(x=x, slacks=[lvl.slack(x) for lvl in levels],
                           n_qp=int(info[3]), status=HQPStatus.SOLVED,
                           freedom=c.freedom.tolist())

    # ---------------------------------------------------------------- helpers
    def _factor_in(self, A: np.ndarray, Z: np.ndarray, cache: dict | None, damping: float = 0.0,
                   band: float = 0.0) -> tuple["_MinNormFactor", np.ndarray]:
        """The factorisation of ``A Z`` and the null-space basis ``Z null(A Z)`` after it.

        With a ``cache`` (the states of one :meth:`begin` with ``share_factorisations``) both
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
                   band: float = 0.0) -> "_MinNormFactor":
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
            return _MinNormFactor("empty", (p,), np.eye(p))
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
                        return _MinNormFactor("wide", (qr, jpvt - 1, Q[:, :m]), Q[:, m:])
                else:  # tall, full column rank: B[:, jpvt] = Q R, y[jpvt] = R⁻¹ Qᵀ r
                    Q, _, info = _orgqr(qr, tau)
                    if info == 0:
                        return _MinNormFactor("tall", (qr, jpvt - 1, Q.T), np.zeros((p, 0)))
        U, s, Vt, rank = self._svd(B, full=True)
        sr, part = s[:rank], 0.0
        if damping > 0.0:
            lam2 = damping_squares(sr, damping, band)
            if lam2.any():
                part = withheld(sr, lam2)
                sr = (sr * sr + lam2) / sr  # y = V (Uᵀ r / sr) = V diag(σ / (σ² + λ²)) Uᵀ r
        return _MinNormFactor("svd", (U[:, :rank].T, sr, Vt[:rank].T), Vt[rank:].T, part)

    def _svd(self, B: np.ndarray, full: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``U, σ, Vᵀ`` of ``B`` (``full``: square U and Vᵀ) and its rank ``σ > rank_tol
        max(1, σ_max)``. LAPACK's divide-and-conquer SVD called directly (what numpy.linalg.svd
        calls, without its ~8 µs of wrapper overhead); numpy only if LAPACK reports a problem."""
        U, s, Vt, info = _gesdd(B, compute_uv=1, full_matrices=int(full))
        if info != 0:
            U, s, Vt = np.linalg.svd(B, full_matrices=full)
        tol = self.rank_tol * max(1.0, s[0] if s.size else 0.0)
        return U, s, Vt, int(np.count_nonzero(s > tol))

    def _pin(self, x_ref: np.ndarray, Z: np.ndarray, A: np.ndarray, target: np.ndarray,
             exact: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """Restrict ``x = x_p + Z y`` to ``A x = target``; returns (x_p, Z, consistent)."""
        f, Z_new = self._factor_in(A, Z, None)
        x_new = x_ref + Z @ f.solve(target - A @ x_ref)
        ok = True
        if exact:
            res = A @ x_new - target
            ok = bool(np.all(np.abs(res) <= self.feas_tol * (1.0 + np.abs(target))))
        return self._orthogonalise(x_new, Z_new), Z_new, ok

    @staticmethod
    def _orthogonalise(x: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Remove from ``x`` its component in span(Z): then ``||x_p + Z y||² = ||x_p||² + ||y||²``."""
        if Z.shape[1] == 0:
            return x.copy()
        return x - Z @ (Z.T @ x)

    def _feasible(self, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> bool:
        if C.shape[0] == 0:
            return True
        cx = C @ x
        # Quick accept: every row within feas_tol (<= its relative tolerance) of its bounds.
        if np.maximum.reduce(np.maximum(lo - cx, cx - hi)) <= self.feas_tol:
            return True
        tol = self.feas_tol * (1.0 + np.abs(cx))
        return bool((cx >= lo - tol).all() and (cx <= hi + tol).all())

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
            res = self.backend.solve(key, H, g, G, lo_all, hi_all, warm=self.warm_start)
            if not res.ok:
                res = self.backend.solve(key, H, g, G, lo_all, hi_all, warm=False)
            if not res.ok and self.fallback is not None:
                # An iterative solver can stall on a nearly degenerate feasible set (a 1-D
                # interval of width 1e-5 made proxsuite hit max_iter); an active-set one cannot.
                alt = self.fallback.solve(key, H, g, G, lo_all, hi_all, warm=False)
                if alt.ok:
                    res = alt
                    self.n_fallback += 1
            if not res.ok:
                return None if res.x is None else (x_p + Z @ res.x[:p], res)
            v = res.x
            if not np.all(np.isfinite(v)):
                return (x_p, QPResult(None, False, "non-finite solution"))
            if self.polish:
                # Exact answer on the active set the QP found (without the regularisation).
                polished = self._polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v)
                if polished is None and self.fallback is not None:
                    # The iterative answer was too rough to name the active set: take the
                    # exact solver's active set instead.
                    alt = self.fallback.solve(key, H, g, G, lo_all, hi_all, warm=False)
                    if alt.ok and np.all(np.isfinite(alt.x)):
                        self.n_fallback += 1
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
