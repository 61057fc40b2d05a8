"""The reference core: strict hierarchical quadratic programming (HQP), the cascade of Kim et
al. eqs. (5) and (8), in numpy.

Pure numpy plus a QP backend (proxsuite by default); nothing here knows about robots. This
is the core ``HierarchicalQP(n, core="reference")`` runs, and the last core of every
:class:`~hqp_bench.qp.cores.FallbackChain`: the compiled core
(:mod:`hqp_bench.qp.compiled`) runs the same algorithm in the numba kernel of
:mod:`hqp_bench.kernels.cascade` and hands to this one what it cannot settle. Its parts:
the factorisations (:mod:`hqp_bench.qp.factorise`) and the level QP
(:mod:`hqp_bench.qp.level_qp`).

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
  settle, the QP backend (proxsuite, warm-started per level slot; for a level with no
  inequality rows of its own the exact fallback backend first, quadprog's dual active set, as
  the compiled core's level QP takes its own) solves it with a tiny Tikhonov term and the
  active-set step makes that answer exact on its active set. Rows with a non-zero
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

from hqp_bench.qp.backends import make_backend
from hqp_bench.qp.cores import SolverSettings
from hqp_bench.qp.factorise import Factorisations
from hqp_bench.qp.level_qp import BackendChain, LevelQP
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level

__all__ = ["CascadeState", "ReferenceCore"]


@dataclass
class CascadeState:
    """The cascade after some levels: ``x = x_p + Z y`` spans their lexicographic optima.

    ``x`` is the current optimum (minimum norm), ``C, c_lo, c_hi`` the inequality rows every
    lower level must respect (hard rows and satisfied inequality rows of higher levels).
    States are values: :meth:`ReferenceCore.push` returns a new one, so a shared prefix of
    several cascades is solved once and continued from. ``factors`` is the factorisation cache
    shared by every state grown from one :meth:`ReferenceCore.begin` with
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
                           freedom=list(self.freedom), withheld=self.withheld)



class ReferenceCore(Factorisations, LevelQP):
    """The numpy cascade of a list of :class:`Level` (eqs. 5 and 8): :meth:`begin`,
    :meth:`push` per level, :meth:`finish`; :meth:`solve` runs them on one
    :class:`~hqp_bench.qp.problem.HQPProblem` and always answers (a failure as its status).

    Keep one instance per cascade that is solved every tick: the backend keeps one warm QP
    object per level slot and problem shape.
    """

    name = "reference"

    def __init__(self, n: int, settings: SolverSettings = SolverSettings()) -> None:
        self.n = int(n)
        self.settings = settings
        self.warm_start = bool(settings.warm_start)
        backend = settings.backend
        self.backend = make_backend(backend) if isinstance(backend, str) else backend
        self.rank_tol = float(settings.rank_tol)
        self.feas_tol = float(settings.feas_tol)
        self.eps_reg = float(settings.eps_reg)
        self.polish = bool(settings.polish)
        self.relax_tol = float(settings.relax_tol)
        fallback = settings.fallback
        if isinstance(fallback, str):
            fallback = None if fallback == getattr(self.backend, "name", "") else make_backend(fallback)
        self.fallback = fallback
        # the level QPs the active-set step does not settle: main backend warm, cold, fallback
        self.backends = BackendChain(self.backend, fallback, self.warm_start)
        self._eye = np.eye(self.n)
        self._no_freedom = np.zeros((self.n, 0))
        self._no_rows, self._no_bounds = np.zeros((0, self.n)), np.zeros(0)  # never written to

    @property
    def n_fallback(self) -> int:
        """Level QPs the fallback backend solved after the main one failed."""
        return self.backends.n_fallback

    def solve(self, problem: HQPProblem, slot: str = "") -> HQPSolution:
        """The cascade of ``problem``, highest priority first; its hard rows hold in every QP.

        ``slot`` names the cascade for warm starting: cascades solved every tick under the same
        slot reuse each other's QP objects level by level.
        """
        state = self.begin(problem.hard, slot, damping=problem.damping, band=problem.band)
        for lvl in problem.levels:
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

