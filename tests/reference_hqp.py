"""Independent, slow but exact reference for strict lexicographic (hierarchical) least squares.

Nothing here is shared with ``hqp_bench.qp.hqp``: it is written from the definition.

Problem
-------
Levels ``(A_k, lo_k, hi_k)``, highest priority first, rows ``lo <= A x <= hi`` (``lo == hi`` an
equality, ``±inf`` a one-sided or free row), and optional ``hard`` rows that must hold exactly.
Level k minimises ``||w_k||²`` subject to ``lo_k <= A_k x + w_k <= hi_k``, every higher level i
keeping its optimal slack ``w_i*`` and the hard rows holding. Among all lexicographic optima the
minimum-norm ``x`` is returned.

Method (``solve_lexicographic``)
--------------------------------
* Every level is one QP in the *full* space ``(x, w_k)``, never a null-space parametrisation.
  Its Hessian is only semidefinite (zero on ``x``), so it is solved by the **proximal-point
  method**: ``x_{j+1} = argmin ||w||² + rho ||x - x_j||²`` over the same constraints, each step
  a strictly convex QP solved exactly by quadprog (Goldfarb-Idnani dual active set). The
  proximal iteration converges to a minimiser of the un-regularised level QP (no bias: the
  regulariser is re-centred every step); iteration stops when the step is below ~1e-14.
* The optimal set of a level is represented exactly, without a two-sided degenerate "pinned
  slack" band: the optimal slack ``w*`` is unique, so every row with ``w_j* != 0`` (and every
  equality row) takes the *same* value ``A_j x`` on the whole optimal set and becomes an equality
  ``A_j x = A_j x̂``; rows with ``w_j* == 0`` stay inequality rows ``lo_j <= A_j x <= hi_j``.
  (Proof: if ``x`` is feasible for the higher levels and ``(x, w*)`` is feasible, ``x`` is
  optimal; ``clip(Ax) - Ax`` is then also an optimal slack and by uniqueness equals ``w*``.)
* The accumulated equality rows are kept as an orthonormal basis of their row space (SVD, so
  duplicated or dependent rows drop out), inequality rows are expressed modulo that row space,
  parallel inequality rows are merged (intervals intersected; a collapsed interval becomes an
  equality) and rows fixed by the equalities are dropped. This only cleans the constraint list
  (quadprog dislikes dependent active constraints); the variables stay the full ``x``.
* A final strictly convex QP ``min ||x||²`` over the last optimal set gives the min-norm point.

Independent checks
------------------
* ``nullspace_recursion``: the closed-form recursion of the paper's eq. (3) for equality stacks.
* ``kkt_residuals``: a solver-free first-order certificate of lexicographic optimality *of a
  given x*: for each level the negative gradient ``2 A_kᵀ w_k`` must lie in the normal cone of the
  higher levels' optimal set at x (checked by NNLS), and ``-x`` in the normal cone of the last
  optimal set. Inductively this certifies every level and the minimum norm.
* ``diagnose``: conditioning of the stacked active rows and "grey zone" slacks or activities, to
  decide whether a case is well-conditioned enough for a 1e-6 comparison.

Generators (all take a seeded ``numpy.random.Generator``) are in ``reference_problems.py``,
imported here under the same names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import quadprog
from scipy.optimize import nnls

from reference_problems import (  # noqa: F401 (R.Problem, R.random_mixed_problem, ...)
    INF, Problem, random_equality_stack, random_hard, random_infeasible_hard, random_mixed_problem,
    random_sequence)


# ----------------------------------------------------------------------------- utilities


class HardInfeasible(Exception):
    """The hard rows admit no point."""


class ReferenceFailure(RuntimeError):
    """quadprog refused a sub-problem (should not happen on generated problems)."""


def as_triplet(level):
    """(A, lo, hi) as float arrays from a tuple or any object with A/lower/upper."""
    if isinstance(level, (tuple, list)):
        A, lo, hi = level
    else:
        A, lo, hi = level.A, level.lower, level.upper
    A = np.atleast_2d(np.asarray(A, dtype=float))
    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    assert lo.shape == hi.shape == (A.shape[0],), (A.shape, lo.shape, hi.shape)
    return A, lo, hi


def slack_of(A, lo, hi, x):
    """Smallest w with lo <= A x + w <= hi."""
    ax = A @ x
    return np.clip(ax, lo, hi) - ax


class _ConstraintSet:
    """A polyhedron {x : E x = e, l <= a x <= u} with a cleaned row list (see module doc)."""

    RANK_TOL = 1e-10  # relative singular-value cut-off for the equality rows (rows normalised)
    PAR_TOL = 1e-12  # |cos| > 1 - PAR_TOL: parallel inequality rows

    def __init__(self, n):
        self.n = n
        self.eq_a = []  # unit rows
        self.eq_v = []
        self.in_rows = []  # (unit row, l, u)
        self._compiled = None

    def copy(self):
        c = _ConstraintSet(self.n)
        c.eq_a, c.eq_v, c.in_rows = list(self.eq_a), list(self.eq_v), list(self.in_rows)
        return c

    def add_eq(self, a, v):
        s = np.linalg.norm(a)
        if s < 1e-14:
            return
        self.eq_a.append(a / s)
        self.eq_v.append(v / s)
        self._compiled = None

    def add_ineq(self, a, l, u):
        if not (np.isfinite(l) or np.isfinite(u)):
            return
        s = np.linalg.norm(a)
        if s < 1e-14:
            return
        self.in_rows.append((a / s, l / s, u / s))
        self._compiled = None

    def compile(self):
        """Return (E, e, Ai, li, ui): orthonormal E, reduced and merged inequality rows."""
        if self._compiled is not None:
            return self._compiled
        n = self.n
        eq_a, eq_v = list(self.eq_a), list(self.eq_v)
        rows = list(self.in_rows)
        for _ in range(50):  # converting collapsed intervals to equalities may repeat
            if eq_a:
                M = np.array(eq_a)
                U, s, Vt = np.linalg.svd(M, full_matrices=False)
                r = int(np.count_nonzero(s > self.RANK_TOL * s[0]))
                E = Vt[:r]
                e = (U[:, :r].T @ np.array(eq_v)) / s[:r]
            else:
                E = np.zeros((0, n))
                e = np.zeros(0)
            reduced = []
            for a, l, u in rows:
                a_par = E @ a
                a_perp = a - E.T @ a_par
                off = a_par @ e  # value of the parallel part on the equality set
                nr = np.linalg.norm(a_perp)
                if nr < 1e-10:
                    continue  # fixed by the equalities (value off, assumed inside [l, u])
                reduced.append([a_perp / nr, (l - off) / nr, (u - off) / nr])
            merged = []
            for a, l, u in reduced:
                for m in merged:
                    c = float(m[0] @ a)
                    if c > 1 - self.PAR_TOL:
                        m[1], m[2] = max(m[1], l), min(m[2], u)
                        break
                    if c < -(1 - self.PAR_TOL):
                        m[1], m[2] = max(m[1], -u), min(m[2], -l)
                        break
                else:
                    merged.append([a, l, u])
            new_eq = [m for m in merged if np.isfinite(m[1]) and np.isfinite(m[2])
                      and m[2] - m[1] <= 1e-12 * (1 + abs(m[1]))]
            if not new_eq:
                break
            for a, l, u in new_eq:  # a collapsed interval: a_perp x = mid on the equality set
                eq_a.append(a)
                eq_v.append(0.5 * (l + u))
            # Inequality rows expressed on the new equality set: restart from the originals.
        keep = merged  # the loop ends when no interval collapsed
        if keep:
            # rows are ⟂ E: on {E x = e}, a x = (E a)·e + a_perp x, hence the shifted bounds
            Ai = np.array([m[0] for m in keep])
            li = np.array([m[1] for m in keep])
            ui = np.array([m[2] for m in keep])
        else:
            Ai, li, ui = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        self._compiled = (E, e, Ai, li, ui)
        return self._compiled


def _quadprog(G, a, Ceq, beq, Cin, bin_):
    """min ½ zᵀGz - aᵀz  s.t.  Ceq z = beq, Cin z >= bin (rows)."""
    C = np.vstack([Ceq, Cin])
    b = np.concatenate([beq, bin_])
    try:
        if C.shape[0] == 0:
            return quadprog.solve_qp(G, a)[0]
        return quadprog.solve_qp(G, a, np.ascontiguousarray(C.T), b, Ceq.shape[0])[0]
    except ValueError as exc:
        raise ReferenceFailure(str(exc)) from exc


# Retries when quadprog trips over degeneracy; beyond 1e-11 only ill-conditioned cases need it
# (``Reference.well_conditioned`` is False for them).
RELAX = (0.0, 1e-13, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5)


def _relaxed(cs, relax):
    E, e, Ai, li, ui = cs.compile()
    if relax:
        li = li - relax * (1.0 + np.abs(li))
        ui = ui + relax * (1.0 + np.abs(ui))
    return E, e, Ai, li, ui


def _level_qp_data(cs, A, lo, hi, relax=0.0):
    """Constraint rows of one level QP in z = (x, w) (w only for rows with a finite bound).

    ``relax`` widens the inherited inequality rows by relax·(1+|bound|): at degenerate
    vertices (more tight rows than dimensions, rounding-level violations) quadprog may
    otherwise declare a feasible problem inconsistent."""
    n = cs.n
    E, e, Ai, li, ui = _relaxed(cs, relax)
    rows = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
    m = rows.size
    I = np.eye(m)
    Ar, lr, hr = A[rows], lo[rows], hi[rows]
    is_eq = lr == hr
    ceq = [np.hstack([Ar[is_eq], I[is_eq]]), np.hstack([E, np.zeros((E.shape[0], m))])]
    beq = [lr[is_eq], e]
    fl = ~is_eq & np.isfinite(lr)
    fu = ~is_eq & np.isfinite(hr)
    cin = [np.hstack([Ar[fl], I[fl]]), -np.hstack([Ar[fu], I[fu]])]
    bin_ = [lr[fl], -hr[fu]]
    gl, gu = np.isfinite(li), np.isfinite(ui)
    cin += [np.hstack([Ai[gl], np.zeros((gl.sum(), m))]),
            -np.hstack([Ai[gu], np.zeros((gu.sum(), m))])]
    bin_ += [li[gl], -ui[gu]]
    return rows, np.vstack(ceq), np.concatenate(beq), np.vstack(cin), np.concatenate(bin_)


def _solve_level(cs, A, lo, hi, x_start, rho_rel=1e-6, max_iter=5000, info=None):
    """Proximal-point solution of  min ||w||²  s.t. lo <= A x + w <= hi, x in cs.

    Stops on the slack: only w (unique) matters, x may wander along the (flat) optimal set.
    """
    for relax in RELAX:
        try:
            return _solve_level_once(cs, A, lo, hi, x_start, rho_rel, max_iter, info, relax)
        except ReferenceFailure:
            if relax == RELAX[-1]:
                raise


def _solve_level_once(cs, A, lo, hi, x_start, rho_rel, max_iter, info, relax):
    n = cs.n
    rows, Ceq, beq, Cin, bin_ = _level_qp_data(cs, A, lo, hi, relax)
    m = rows.size
    if m == 0:
        return x_start.copy(), 0
    Ar, lr, hr = A[rows], lo[rows], hi[rows]
    rho = rho_rel * max(1.0, float(np.linalg.norm(Ar, 2)) ** 2)
    G = np.diag(np.concatenate([np.full(n, rho), np.full(m, 2.0)]))
    x = x_start.copy()
    w = slack_of(Ar, lr, hr, x)
    floor = 0
    it = 0
    for it in range(1, max_iter + 1):
        z = _quadprog(G, np.concatenate([rho * x, np.zeros(m)]), Ceq, beq, Cin, bin_)
        x = z[:n]
        w_new = slack_of(Ar, lr, hr, x)
        dw = float(np.linalg.norm(w_new - w))
        w = w_new
        scale = 1.0 + float(np.linalg.norm(Ar @ x))
        if dw <= 1e-15 * scale:
            break
        floor = floor + 1 if dw <= 1e-13 * scale else 0
        if floor >= 3:
            break
    if info is not None:
        info["prox_iterations"].append(it)
        info["relax"] = max(info.get("relax", 0.0), relax)
    return x, it


def _min_norm(cs, info=None):
    n = cs.n
    for relax in RELAX:
        E, e, Ai, li, ui = _relaxed(cs, relax)
        gl, gu = np.isfinite(li), np.isfinite(ui)
        Cin = np.vstack([Ai[gl], -Ai[gu]])
        bin_ = np.concatenate([li[gl], -ui[gu]])
        try:
            x = _quadprog(np.eye(n), np.zeros(n), E, e, Cin, bin_)
        except ReferenceFailure:
            if relax == RELAX[-1]:
                raise
            continue
        if info is not None:
            info["relax"] = max(info.get("relax", 0.0), relax)
        return x


def _add_level_rows(cs, A, lo, hi, x, w, tol_w):
    """Add the optimal set of a level (given an optimal point x and its slack w) to cs."""
    for j in range(A.shape[0]):
        if not (np.isfinite(lo[j]) or np.isfinite(hi[j])):
            continue
        ax = float(A[j] @ x)
        big = abs(w[j]) > tol_w * (1.0 + abs(ax))
        if lo[j] == hi[j]:
            cs.add_eq(A[j], ax if big else lo[j])
        elif big:
            cs.add_eq(A[j], ax)
        else:
            cs.add_ineq(A[j], lo[j], hi[j])


def solve_lexicographic(levels, hard=None, tol_w=1e-9, return_info=False):
    """Exact lexicographic min-norm solution. Returns (x, slacks) [, info dict].

    ``levels``: list of (A, lo, hi); ``hard``: (A, lo, hi) or None. Raises HardInfeasible.
    """
    levels = [as_triplet(L) for L in levels]
    hard_t = as_triplet(hard) if hard is not None else None
    if levels:
        n = levels[0][0].shape[1]
    elif hard_t is not None:
        n = hard_t[0].shape[1]
    else:
        raise ValueError("need at least one level or hard to know n")
    cs = _ConstraintSet(n)
    info = {"prox_iterations": [], "relax": 0.0}
    x = np.zeros(n)
    if hard_t is not None:
        Ah, lh, hh = hard_t
        xh, _ = _solve_level(cs, Ah, lh, hh, x, info=info)
        wh = slack_of(Ah, lh, hh, xh)
        if np.max(np.abs(wh), initial=0.0) > 1e-9 * (1 + np.max(np.abs(Ah @ xh), initial=0.0)):
            raise HardInfeasible(f"hard rows infeasible, min slack norm {np.linalg.norm(wh):.3e}")
        for j in range(Ah.shape[0]):
            if lh[j] == hh[j]:
                cs.add_eq(Ah[j], lh[j])
            else:
                cs.add_ineq(Ah[j], lh[j], hh[j])
        x = xh
    level_x = []
    for A, lo, hi in levels:
        x, _ = _solve_level(cs, A, lo, hi, x, info=info)
        w = slack_of(A, lo, hi, x)
        level_x.append(x.copy())
        _add_level_rows(cs, A, lo, hi, x, w, tol_w)
    x = _min_norm(cs, info)
    slacks = [slack_of(A, lo, hi, x) for A, lo, hi in levels]
    if return_info:
        info["level_x"] = level_x
        return x, slacks, info
    return x, slacks


# ------------------------------------------------------------------- null-space recursion


def _pinv_abs(M, tol):
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    keep = s > tol
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


def nullspace_recursion(Js, xds, rcond=1e-10):
    """Paper eq. (3) for k levels: x_k = x_{k-1} + pinv(J_k N_{k-1})(xd_k - J_k x_{k-1}),
    N_k = N_{k-1} - pinv(J_k N_{k-1}) J_k N_{k-1}; x_0 = 0, N_0 = I.

    The singular-value cut-off is absolute (``rcond * max(1, ||J_k||)``), so directions already
    used by higher levels (``J_k N`` ~ 1e-16) are dropped instead of amplified.
    """
    n = np.asarray(Js[0]).shape[1]
    x = np.zeros(n)
    N = np.eye(n)
    for J, xd in zip(Js, xds):
        J = np.atleast_2d(np.asarray(J, dtype=float))
        JN = J @ N
        P = _pinv_abs(JN, rcond * max(1.0, np.linalg.norm(J, 2)))
        x = x + P @ (np.asarray(xd, dtype=float) - J @ x)
        N = N - P @ JN
    return x


# ------------------------------------------------------------------- certificate / diagnosis


def _cone_residual(g, eq_normals, in_normals):
    """min || g - Σ ν_i e_i - Σ μ_j c_j ||, μ >= 0 (ν free)."""
    n = g.size
    if eq_normals:
        E = np.array(eq_normals)
        U, s, Vt = np.linalg.svd(E, full_matrices=False)
        Q = Vt[s > 1e-10 * s[0]].T
        proj = lambda v: v - Q @ (Q.T @ v)  # noqa: E731
    else:
        proj = lambda v: v  # noqa: E731
    gp = proj(g)
    if not in_normals:
        return float(np.linalg.norm(gp))
    C = np.array([proj(c) for c in in_normals]).T.reshape(n, -1)
    _, r = nnls(C, gp, maxiter=50 * (C.shape[1] + n))
    return float(r)


def kkt_residuals(levels, hard, x, tol_w=1e-7, tol_act=1e-7):
    """First-order certificate of lexicographic min-norm optimality of ``x``.

    Returns dict: ``hard_violation`` (max violation of the hard rows), ``levels`` (per level,
    distance of 2 A_kᵀ w_k to the normal cone of the higher levels' optimal set at x, divided
    by 1 + ||2 A_kᵀ w_k||), ``min_norm`` (same for -x over the last optimal set, relative to 1 +
    ||x||). All ~0 for the exact solution; rows within ``tol_act`` of a bound count as active and
    slacks above ``tol_w`` as non-zero.
    """
    x = np.asarray(x, dtype=float)
    eqn, inn = [], []
    out = {"hard_violation": 0.0, "levels": [], "min_norm": 0.0}

    def add_rows(A, lo, hi, w, is_hard):
        for j in range(A.shape[0]):
            a = A[j]
            if not (np.isfinite(lo[j]) or np.isfinite(hi[j])):
                continue
            ax = float(a @ x)
            sc = 1.0 + abs(ax)
            if lo[j] == hi[j] or (not is_hard and abs(w[j]) > tol_w * sc):
                eqn.append(a)
                continue
            tl = np.isfinite(lo[j]) and ax - lo[j] <= tol_act * sc
            tu = np.isfinite(hi[j]) and hi[j] - ax <= tol_act * sc
            if tl and tu:
                eqn.append(a)
            elif tl:
                inn.append(-a)
            elif tu:
                inn.append(a)

    if hard is not None:
        Ah, lh, hh = as_triplet(hard)
        wh = slack_of(Ah, lh, hh, x)
        out["hard_violation"] = float(np.max(np.abs(wh), initial=0.0))
        add_rows(Ah, lh, hh, wh, True)
    for L in levels:
        A, lo, hi = as_triplet(L)
        w = slack_of(A, lo, hi, x)
        g = 2.0 * A.T @ w
        out["levels"].append(_cone_residual(g, eqn, inn) / (1.0 + np.linalg.norm(g)))
        add_rows(A, lo, hi, w, False)
    out["min_norm"] = _cone_residual(-x, eqn, inn) / (1.0 + np.linalg.norm(x))
    return out


def diagnose(levels, hard, x, grey=(1e-9, 1e-6)):
    """Conditioning of a solution: returns dict with ``cond`` (max over k of the condition
    number of the stacked active rows of hard + levels 1..k, rows normalised, singular values
    below 1e-10·s_max counted as exact zeros), ``grey_slack`` / ``grey_activity`` (a slack, or the
    distance of a satisfied inequality row to a bound, strictly inside the grey window, i.e.
    neither clearly zero nor clearly non-zero) and ``well_conditioned``."""
    x = np.asarray(x, dtype=float)
    lo_g, hi_g = grey
    rows = []
    cond = 1.0
    grey_slack = grey_act = False

    def collect(A, lo, hi, is_hard):
        nonlocal grey_slack, grey_act
        ax = A @ x
        w = np.clip(ax, lo, hi) - ax
        for j in range(A.shape[0]):
            if not (np.isfinite(lo[j]) or np.isfinite(hi[j])):
                continue
            sc = 1.0 + abs(ax[j])
            aw = abs(w[j]) / sc
            nrm = np.linalg.norm(A[j])
            if nrm < 1e-14:
                continue
            if lo_g < aw < hi_g:
                grey_slack = True
            if lo[j] == hi[j] or aw >= hi_g:
                rows.append(A[j] / nrm)
                continue
            d = min(ax[j] - lo[j], hi[j] - ax[j]) / sc
            if d <= lo_g:
                rows.append(A[j] / nrm)
            elif d < hi_g:
                grey_act = True

    def stacked_cond():
        if not rows:
            return 1.0
        s = np.linalg.svd(np.array(rows), compute_uv=False)
        nz = s[s > 1e-10 * s[0]]
        return float(s[0] / nz[-1])

    if hard is not None:
        collect(*as_triplet(hard), True)
        cond = max(cond, stacked_cond())
    for L in levels:
        collect(*as_triplet(L), False)
        cond = max(cond, stacked_cond())
    return {"cond": cond, "grey_slack": grey_slack, "grey_activity": grey_act,
            "well_conditioned": bool(cond < 1e6 and not grey_slack and not grey_act)}


# ------------------------------------------------------ the reference solution of a Problem


@dataclass
class Reference:
    x: np.ndarray
    slacks: list
    diag: dict
    kkt: dict

    @property
    def failed(self) -> bool:
        return bool(self.diag.get("failed", False))

    @property
    def well_conditioned(self) -> bool:
        if self.failed:
            return False
        kkt_ok = max(self.kkt["levels"] + [self.kkt["min_norm"]]) < 1e-7 and \
            self.kkt["hard_violation"] < 1e-9
        return self.diag["well_conditioned"] and kkt_ok


def reference_solution(problem: Problem) -> Reference:
    """Reference solution with diagnosis. A quadprog failure (only seen on deliberately
    ill-conditioned cases) gives a Reference with ``failed`` True and NaN data."""
    try:
        x, slacks, info = solve_lexicographic(problem.levels, problem.hard, return_info=True)
    except ReferenceFailure as exc:
        nan = np.full(problem.n, np.nan)
        return Reference(nan, [np.full(A.shape[0], np.nan) for A, _, _ in problem.levels],
                         {"failed": True, "error": str(exc), "well_conditioned": False},
                         {"levels": [], "min_norm": np.nan, "hard_violation": np.nan})
    d = diagnose(problem.levels, problem.hard, x)
    d["relax"] = info["relax"]
    if info["relax"] > 1e-11:
        d["well_conditioned"] = False
    return Reference(x, slacks, d, kkt_residuals(problem.levels, problem.hard, x, 1e-9, 1e-9))
