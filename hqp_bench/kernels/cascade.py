"""The compiled cascade kernel (numba, nopython): the strict HQP cascade of :mod:`hqp_bench.qp.hqp`
written over preallocated buffers, one call (:func:`run_program`) per tick; it allocates nothing
(:mod:`.arena`).

This module is imported only through :mod:`hqp_bench.kernels.build`, which handles numba's absence or a
failed build. It implements, level by level, exactly the algorithm of
:meth:`hqp_bench.qp.hqp.HierarchicalQP.begin` / ``push`` / ``finish`` (the *reference* core):

* hard equality rows pinned (``x = x_p + Z y``, eq. 5), hard inequality rows inherited
  (:func:`_hard_snapshot`);
* an equality level in closed form (minimum-norm least squares of ``A Z y = b - A x_p``),
  accepted when it satisfies the inherited inequality rows (:func:`_closed_form`);
* an inequality-only level already satisfied at the current optimum merely inherited
  (:func:`_inherit_if_satisfied`);
* otherwise the level QP over ``(y, slacks)`` by the exact primal active-set step (KKT-checked),
  the rows with a non-zero slack or a non-zero multiplier pinned, the satisfied ones inherited
  (:func:`_level_by_qp`, :mod:`.level_qp`);
* blended bounds (eq. 11/17, ``β l + (1-β) A x_ref``) computed here from the offset cascade's
  solution, but only for a level that still has freedom (an offset never needed is never asked
  for; :func:`_solve_level`);
* the minimum-norm finish (:func:`_finish`).

The rank of every ``A Z`` is decided by an SVD (``σ > rank_tol max(1, σ_max)``), the test the
reference applies whenever its pivoted QR cannot prove full rank; both give the same solution
up to rounding (:mod:`.dense`). What the active-set step cannot settle is reported
(``UNSETTLED``) and the caller solves that cascade with the reference core, whose QP backend
(proxsuite, quadprog) decides it.

State of a cascade after ``j`` levels is snapshot ``j`` of its slot ``k`` (the arrays ``sX``,
``sZ``, ``sI``, ``sC``, ``sCb`` of :class:`~hqp_bench.kernels.workspace.Workspace`): ``x``,
``x_p``, ``Z[:, :p]``, and the inherited rows ``C[:mc]`` (rows only ever append, so a snapshot
of the rows is a count). A cascade that shares a prefix with one solved before starts from that
one's snapshot (copied), a cascade that needs an offset solution stops at that level (status
``NEED_REF``) and resumes from its own snapshot once the offset is known.

**Tables** (what :func:`run_program` reads). The rows of the tick are written once, per task,
into ``rows``, bounds in ``bounds[0:2]``; ``rows[hr0:hr0 + mh]`` are the hard rows. Each
cascade ``c`` stacks its levels' rows from there (``row_map[i] = (source row, β index into
prm)``) into its own rows ``meta[c, META_FIRST_ROW]`` on (``META_ROWS`` of them), their β into
``bounds[2]``; ``bounds[3:5]`` receive the bounds used (blended where blended). ``meta[c]``
(columns ``META_*`` of :mod:`hqp_bench.kernels.codes`) = (first row, rows, first
``level_table`` column, levels, first ``offsets`` row, offsets, first ``row_map`` row, mh, hr0,
snapshot slot, start slot, start level, first level to solve, reference weight slot);
``level_table`` (4, ·): per level row offsets (relative to the cascade), offset index, and
(written) the freedom entering each level and its level solves; ``offsets`` rows: the offsets'
solutions, last column 1 once known; ``offset_of[meta[c, META_FIRST_REF] + r]`` the cascade of
offset r (−1: not in this program, the caller supplies it); ``xs[c]`` the solution of cascade
c; ``shared[c, c2]`` the levels c and c2 have in common. ``prm`` = the header (slots ``PRM_*``
of :mod:`hqp_bench.kernels.codes`: rank_tol, feas_tol, relax_tol, the damping's λ_max² and
band, the Λ² of the cascades of weight 1), then the β values the rows index.

**Reference weight.** ``meta[c, META_WEIGHT_SLOT]`` names the ``prm`` slot of the weight ``w =
1 - β`` with which cascade c's solution enters the blended rows offset by it (−1: c is not such
a reference, or its caller widened its hard rows itself). A reference cascade takes the
two-sided hard inequality rows widened about their middle by ``1 / w`` (``w = 0``: left out):
the offset term ``(1 - β) A x_ref`` is then bounded by the limits themselves, and a reference
whose weighted torque stays within them never touches its widened rows
(``docs/transitions.md``, "Torque limits in the reference cascades"). Its equality levels are
damped near a rank loss with ``Λ² = λ_max² (1 - w)`` (the closed form by :func:`_min_norm_factor`,
the level QP with damping rows). Cascades of different weights share no snapshot.

**Dynamics** (eq. 6), when ``M`` (n, n) is given: with ``τ_max`` (n) the hard rows are the
torque limits (:func:`_begin_call`), and ``M q̈ + h`` is clipped to ``±τ_max`` (the hard rows
hold to the solver's tolerance, about 1e-7 relative: the clip takes off that rounding); status
``NON_FINITE`` if q̈ or τ is not finite.

**One entry.** :func:`run_program` is the kernel's entry; :class:`~hqp_bench.kernels.workspace.Workspace`
runs a single cascade as a one-cascade program of it. The functions it calls are linked into
it and optimised there (:func:`hqp_bench.kernels.build._build_options` optimises them only lightly
on their own, since only their caller's optimisation of them is ever run); the heavy helpers
(a level, :func:`_solve_level`; the level QP, the null-space update, the minimum-norm factors)
are called by address (:func:`~hqp_bench.kernels.arena._at`), built once in their own libraries,
on a first build in a second process while this one builds :func:`run_program`. A function
called the ordinary way is linked into each caller and built again there, with all it calls:
the steps are therefore at most one call below a function built on its own.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from hqp_bench.kernels import dense, dual_qp, level_qp
# every declared helper under its name here: build.load compiles them from this module, in the
# order of SIGNATURES (dense's, then level_qp's)
from hqp_bench.kernels.arena import (_F, _I, _IC, _MC, _S, _SI, _VC, CALLED_AT, SIGNATURES,  # noqa: F401
                                     _at, _called_at, _mat, _rest, _vec)
from hqp_bench.kernels.build import require_keyed_cache
# The status codes and the meta columns live in hqp_bench.kernels.codes; numba freezes them
# into the compiled code (codes.py is a kernel file: a change there rebuilds the kernels).
from hqp_bench.kernels.codes import (
    BAD_ROWS, INFEASIBLE, META_FIRST_LEVEL, META_FIRST_REF, META_FIRST_RMAP, META_FIRST_ROW,
    META_FIRST_TO_SOLVE, META_HARD_ROWS, META_HARD_START, META_LEVELS, META_REFS, META_ROWS,
    META_SLOT, META_START_LEVEL, META_START_SLOT, META_WEIGHT_SLOT, NEED_REF, NON_FINITE,
    NUMERICAL, PRM_BAND, PRM_BLEND_DAMPING, PRM_DAMPING, PRM_FEAS_TOL, PRM_RANK_TOL,
    PRM_RELAX_TOL, SOLVED, UNSETTLED)
from hqp_bench.kernels.dense import (  # noqa: F401
    _copy, _copy2, _damping_square, _eye, _factor_solve, _feasible, _ifill, _jacobi,
    _lstsq, _lu_solve, _min_norm_factor, _min_norm_factor_at, _mm, _mm_cols, _mtm, _mtv, _mv,
    _mv4, _null_apply, _qr_factor, _svd_factor, _zero, _zero2)
from hqp_bench.kernels.dual_qp import _dual_active_set  # noqa: F401
from hqp_bench.kernels.level_qp import (_hinge_solve, _level_qp, _level_qp_hinge,  # noqa: F401
                                        _null_update, _orthogonalise, _polish)

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

#: the kernel modules besides this one (build.load reports a build of any of their functions)
MODULES = (dense, dual_qp, level_qp)

# run_program's calls of the heavy helpers, by address (_at)
_level_qp_at = _at("_level_qp")
_null_update_at = _at("_null_update")


# ------------------------------------------------------------------ tables and snapshots
@njit(cache=True, _nrt=False)
def _copy_snapshot(sX, sZ, sI, sC, sCb, k_from, j_from, k_to, j_to):
    """Snapshot ``j_to`` of slot ``k_to`` set to snapshot ``j_from`` of slot ``k_from`` (the
    inherited rows copied only between slots: within one they are a count)."""
    n = sZ.shape[2]
    _copy(sX[0, k_to, j_to], sX[0, k_from, j_from])
    _copy(sX[1, k_to, j_to], sX[1, k_from, j_from])
    p = sI[0, k_from, j_from]
    sI[0, k_to, j_to] = p
    for i in range(n):
        for j in range(p):
            sZ[k_to, j_to, i, j] = sZ[k_from, j_from, i, j]
    mc = sI[1, k_from, j_from]
    sI[1, k_to, j_to] = mc
    if k_from != k_to:
        _copy2(sC[k_to, :mc], sC[k_from, :mc])
        _copy(sCb[0, k_to, :mc], sCb[0, k_from, :mc])
        _copy(sCb[1, k_to, :mc], sCb[1, k_from, :mc])


@njit(cache=True, _nrt=False)
def _blend_bounds(A, lo, hi, beta, ref_x, r0, r1, lo_b, hi_b):
    """Rows r0:r1 of a level blended towards the offset solution ``ref_x`` (eq. 11/17:
    ``β l + (1-β) A x_ref`` for each finite bound), into ``lo_b``/``hi_b``."""
    n = A.shape[1]
    for a in range(r0, r1):
        rv = 0.0
        for j in range(n):
            rv += A[a, j] * ref_x[j]
        bb = beta[a]
        lo_b[a] = bb * lo[a] + (1.0 - bb) * rv if np.isfinite(lo[a]) else lo[a]
        hi_b[a] = bb * hi[a] + (1.0 - bb) * rv if np.isfinite(hi[a]) else hi[a]


@njit(cache=True, _nrt=False)
def _stack_cascade(rows, lo, hi, bt, prm, row_map, g0, r0, m):
    """A cascade's rows stacked from the tick's rows: row ``r0 + i`` is row ``row_map[g0 + i, 0]``
    with the β of ``prm[row_map[g0 + i, 1]]`` (a row may be its own source)."""
    for i in range(m):
        src = row_map[g0 + i, 0]
        if src != r0 + i:
            _copy(rows[r0 + i], rows[src])
            lo[r0 + i] = lo[src]
            hi[r0 + i] = hi[src]
        bt[r0 + i] = prm[row_map[g0 + i, 1]]


@njit(cache=True, _nrt=False)
def _rows_ok(rows, lo, hi, end):
    """The index of the first of rows[:end] that is not finite or whose bounds are NaN,
    unreachable (lower = +inf, upper = -inf) or crossed (lower > upper); -1 if none."""
    n = rows.shape[1]
    for i in range(end):
        if not (lo[i] <= hi[i]) or lo[i] == np.inf or hi[i] == -np.inf:
            return i
        for j in range(n):
            if not np.isfinite(rows[i, j]):
                return i
    return -1


@njit(cache=True, _nrt=False)
def _ref_weight(prm, meta, c):
    """The reference weight ``w`` of cascade c (1: not a reference; see run_program)."""
    slot = meta[c, META_WEIGHT_SLOT]
    return prm[slot] if slot >= 0 else 1.0


@njit(cache=True, _nrt=False)
def _begin_call(rows, bounds, meta, M, h, tau_max, out):
    """A call's start: ``out`` reset, the torque limits written as the hard rows when the call
    has dynamics (``rows[hr0 + i] = M[i]``, ``-τ_max - h <= · <= τ_max - h``, eq. 6). Returns
    the first of the tick's rows as written that is not usable (:func:`_rows_ok`), -1 if none."""
    n = rows.shape[1]
    mh = meta[0, META_HARD_ROWS]
    hr0 = meta[0, META_HARD_START]
    out[0] = SOLVED
    out[1] = -1
    out[2] = -1
    out[3] = 0
    out[4] = 0
    out[5] = -1
    for c in range(meta.shape[0]):
        out[6 + c] = 0
    if tau_max.shape[0] and M.shape[0]:  # the torque limits as the hard rows
        for i in range(mh):
            for j in range(n):
                rows[hr0 + i, j] = M[i, j]
            bounds[0, hr0 + i] = -tau_max[i] - h[i]
            bounds[1, hr0 + i] = tau_max[i] - h[i]
    return _rows_ok(rows, bounds[0], bounds[1], hr0 + mh)


@njit(cache=True, _nrt=False)
def _start_of(c, rows, bounds, prm, row_map, meta, offsets, offset_of, shared, xs, reached,
              pending):
    """Where cascade ``c`` starts: (snapshot slot, its level, the first level to solve). On a
    first visit its rows are stacked and it starts from the longest prefix (``shared``) of a
    cascade of the same reference weight already solved or started this call (start slot −2
    in ``meta``), or from the snapshot the table names (≥ 0: slot and level; −1: the hard
    rows). On a resumption it starts from its own snapshot, the offset it waited for copied in
    from that cascade's solution."""
    n = rows.shape[1]
    f0 = meta[c, META_FIRST_REF]
    if reached[c] < 0:
        _stack_cascade(rows, bounds[0], bounds[1], bounds[2], prm, row_map,
                       meta[c, META_FIRST_RMAP], meta[c, META_FIRST_ROW], meta[c, META_ROWS])
        for r in range(meta[c, META_REFS]):
            if offset_of[f0 + r] >= 0:
                offsets[f0 + r, n] = 0.0
        if meta[c, META_START_SLOT] > -2:
            return (meta[c, META_START_SLOT], meta[c, META_START_LEVEL],
                    meta[c, META_FIRST_TO_SOLVE])
        best = -1
        blen = -1
        for c2 in range(meta.shape[0]):
            if reached[c2] >= 0 and _ref_weight(prm, meta, c2) == _ref_weight(prm, meta, c):
                ln = min(shared[c, c2], reached[c2])
                if ln > blen:
                    blen = ln
                    best = c2
        if best < 0:
            return -1, 0, 0
        return meta[best, META_SLOT], blen, blen
    if pending[c] >= 0:
        r = pending[c]
        oc = offset_of[f0 + r]
        for j in range(n):
            offsets[f0 + r, j] = xs[oc, j]
        offsets[f0 + r, n] = 1.0
        pending[c] = -1
    return meta[c, META_SLOT], reached[c], reached[c]


# ------------------------------------------------------------------ a cascade, level by level
@njit(cache=True, _nrt=False)
def _min_norm_point(xp, Z, p, C, clo, chi, mc, prm, S, SI, fns, x_out):
    """``x_out`` = the minimum-norm point ``x_p + Z y`` of the inherited rows ``C[:mc]`` (a level
    QP with no rows of its own); returns whether the level QP settled it (else ``x_out`` is
    left as it was)."""
    n = xp.shape[0]
    empty = _mat(S, 0, 0, n)
    none = _vec(S, 0, 0)
    guess = _vec(S, 0, p)
    _zero(guess)
    y = _vec(S, p, p)
    own = _vec(SI, 0, 0)
    inh = _vec(SI, 0, mc)
    settled, _, _ = _level_qp_at(fns, (xp, Z, p, empty, none, empty, none, none, C, clo, chi, mc,
                                       guess, False, True, prm[PRM_FEAS_TOL], prm[PRM_RELAX_TOL],
                                       prm[PRM_RANK_TOL], 0.0, 0.0, _rest(S, 2 * p),
                                       _rest(SI, mc), y, own, inh))
    if settled:
        _mv(Z[:, :p], y, x_out)
        for i in range(n):
            x_out[i] = xp[i] + x_out[i]
    return settled


@njit(cache=True, _nrt=False)
def _hard_snapshot(HA, hlo, hhi, w_ref, sX, sZ, sI, sC, sCb, k, prm, S, SI, fns):
    """Snapshot 0 of slot ``k`` from the hard rows ``HA`` (bounds ``hlo``, ``hhi``): their
    equality rows pinned (``x = x_p + Z y``, eq. 5), their inequality rows inherited, and, when
    ``x`` = 0 breaks those, their minimum-norm point. In a reference cascade (weight ``w_ref``
    < 1) the two-sided rows are widened about their middle by ``1 / w_ref`` (left out at 0;
    see :func:`run_program`). Returns (status, level solves)."""
    n = HA.shape[1]
    mh = HA.shape[0]
    rank_tol = prm[PRM_RANK_TOL]
    feas_tol = prm[PRM_FEAS_TOL]
    x0 = sX[0, k, 0]
    xp0 = sX[1, k, 0]
    Z = sZ[k, 0]
    C = sC[k]
    clo = sCb[0, k]
    chi = sCb[1, k]
    st = SOLVED
    for i in range(n):
        x0[i] = 0.0
        xp0[i] = 0.0
    _eye(Z)
    sI[0, k, 0] = n
    sI[1, k, 0] = 0
    n_eq = 0
    for i in range(mh):
        if hlo[i] == hhi[i]:
            n_eq += 1
    if n_eq:
        P = _mat(S, 0, n_eq, n)
        w = n_eq * n
        t = _vec(S, w, n_eq)
        w += n_eq
        a = 0
        for i in range(mh):
            if hlo[i] == hhi[i]:
                _copy(P[a], HA[i])
                t[a] = hlo[i]
                a += 1
        FV = _mat(S, w, n, n)
        w += n * n
        fs = _vec(S, w, n)
        w += n
        FU = _mat(S, w, n, n_eq)
        w += n * n_eq
        FN = _mat(S, w, n, n)
        w += n * n
        xn = _vec(S, w, n)
        w += n
        res = _vec(S, w, n_eq)
        w += n_eq
        r, implicit, _ = _min_norm_factor_at(fns, (P, rank_tol, 0.0, 0.0, _rest(S, w), SI, FV,
                                                   fs, FU, FN))
        _factor_solve(FV[:, :r], fs[:r], FU[:r], t, _rest(S, w), xn)
        _mv(P, xn, res)
        for a in range(n_eq):
            if abs(res[a] - t[a]) > feas_tol * (1.0 + abs(t[a])):
                st = INFEASIBLE
        q = n - r
        if implicit:
            _null_apply(Z, n, FN, r, _rest(S, w))  # Z is the identity: Q's last q columns
        else:
            _copy2(Z[:, :q], FN[:, :q])
        sI[0, k, 0] = q
        _orthogonalise(xn, Z, q, xp0, _rest(S, w))
        _copy(x0, xp0)
    if st != SOLVED:
        return st, 0
    mc = 0
    wide = w_ref < 1.0
    for i in range(mh):
        lo_i = hlo[i]
        hi_i = hhi[i]
        if lo_i != hi_i and (np.isfinite(lo_i) or np.isfinite(hi_i)):
            if wide and np.isfinite(lo_i) and np.isfinite(hi_i):
                if w_ref <= 0.0:
                    continue  # weight 0: the row is left out
                mid = 0.5 * (lo_i + hi_i)
                half = 0.5 * (hi_i - lo_i) / w_ref
                lo_i = mid - half
                hi_i = mid + half
            _copy(C[mc], HA[i])
            clo[mc] = lo_i
            chi[mc] = hi_i
            mc += 1
    sI[1, k, 0] = mc
    if mc and not _feasible(C, clo, chi, mc, x0, feas_tol):
        p = sI[0, k, 0]
        if not _min_norm_point(xp0, Z, p, C, clo, chi, mc, prm, S, SI, fns, x0):
            return UNSETTLED, 1
        _orthogonalise(x0, Z, p, xp0, S)
        return SOLVED, 1
    return SOLVED, 0


@njit(cache=True, _nrt=False)
def _closed_form(Ae, be, y, x, xp, Z, p, C, clo, chi, mc, damping, prm, S, SI, fns):
    """An equality level in closed form: ``y`` = the minimum-norm least-squares solution of
    ``Ae Z y = be - Ae x_p`` (damped near a rank loss when ``damping`` > 0, :mod:`hqp_bench.qp.
    damping`; no direction is damped where the QR proves ``σ_min >= ε``), accepted when ``x_p +
    Z y`` satisfies the inherited rows: then ``x`` is that, ``Z`` its null-space basis and
    ``x_p`` its component outside it. Returns (accepted, the freedom left, the fraction of a
    step the damping withheld)."""
    n = x.shape[0]
    n_eq = Ae.shape[0]
    rank_tol = prm[PRM_RANK_TOL]
    band = prm[PRM_BAND]
    withheld = 0.0
    Zp = Z[:, :p]
    B = _mat(S, 0, n_eq, p)
    w = n_eq * p
    FV = _mat(S, w, p, p)
    w += p * p
    fs = _vec(S, w, p)
    w += p
    FU = _mat(S, w, p, n_eq)
    w += p * n_eq
    FN = _mat(S, w, p, p)
    w += p * p
    rb = _vec(S, w, n_eq)
    w += n_eq
    x_try = _vec(S, w, n)
    w += n
    _mm_cols(Ae, Z, p, B)
    r, implicit, withheld = _min_norm_factor_at(fns, (B, rank_tol, damping, band, _rest(S, w), SI,
                                                      FV, fs, FU, FN))
    _mv(Ae, xp, rb)
    for a in range(n_eq):
        rb[a] = be[a] - rb[a]
    _factor_solve(FV[:, :r], fs[:r], FU[:r], rb, _rest(S, w), y)
    _mv4(Zp, y, x_try)
    for j in range(n):
        x_try[j] = xp[j] + x_try[j]
    if not _feasible(C, clo, chi, mc, x_try, prm[PRM_FEAS_TOL]):
        return False, p, withheld
    _copy(x, x_try)
    q = p - r
    if implicit:
        _null_apply(Z, p, FN, r, _rest(S, w))
    elif q:
        Znew = _mat(S, w, n, q)
        _mm(Zp, FN[:, :q], Znew)
        _copy2(Z[:, :q], Znew)
    _orthogonalise(x_try, Z, q, xp, _rest(S, w))
    return True, q, withheld


@njit(cache=True, _nrt=False)
def _inherit_if_satisfied(Ai, li, ui, x, C, clo, chi, mc, feas_tol, S):
    """An inequality-only level that ``x`` satisfies already: its rows appended to the
    inherited rows ``C[mc:]``. Returns whether it did."""
    n_in = Ai.shape[0]
    ax = _vec(S, 0, n_in)
    _mv(Ai, x, ax)
    for a in range(n_in):
        tol = feas_tol * (1.0 + abs(ax[a]))
        if ax[a] < li[a] - tol or ax[a] > ui[a] + tol:
            return False
    for a in range(n_in):
        _copy(C[mc + a], Ai[a])
        clo[mc + a] = li[a]
        chi[mc + a] = ui[a]
    return True


@njit(cache=True, _nrt=False)
def _level_by_qp(A, lo_b, hi_b, r0, r1, Ae, be, Ai, li, ui, y, x, xp, Z, p, C, clo, chi, mc,
                 damping, prm, S, SI, fns):
    """A level by the level QP (:func:`~hqp_bench.kernels.level_qp._level_qp`, warm-started
    from the closed form's ``y`` of an equality level), then its equality rows, its violated
    inequality rows and the rows with a non-zero multiplier pinned (``Z`` narrowed, in the
    reference's order) and its satisfied inequality rows inherited. Returns (status, the freedom
    left, the inherited rows now, the fraction of a step the damping withheld)."""
    n = x.shape[0]
    n_eq = Ae.shape[0]
    n_in = Ai.shape[0]
    rank_tol = prm[PRM_RANK_TOL]
    feas_tol = prm[PRM_FEAS_TOL]
    yq = _vec(S, 0, p)
    w = p
    xn = _vec(S, w, n)
    w += n
    ax = _vec(S, w, n_in)
    w += n_in
    own = _vec(SI, 0, n_in)
    inh = _vec(SI, n_in, mc)
    viol = _vec(SI, n_in + mc, n_in)
    wi = 2 * n_in + mc
    settled, m_c, part = _level_qp_at(fns, (xp, Z, p, Ae, be, Ai, li, ui, C, clo, chi, mc, y,
                                            n_in == 0, False, feas_tol, prm[PRM_RELAX_TOL],
                                            rank_tol, damping, prm[PRM_BAND], _rest(S, w),
                                            _rest(SI, wi), yq, own, inh))
    if not settled:
        return UNSETTLED, p, mc, part
    _mv(Z[:, :p], yq, xn)
    for j in range(n):
        xn[j] = xp[j] + xn[j]
    for j in range(n):
        if not np.isfinite(xn[j]):
            return NUMERICAL, p, mc, part
    _copy(x, xn)
    n_pin = n_eq
    _ifill(viol, 0)
    if n_in:
        _mv(Ai, xn, ax)
        for a in range(n_in):
            d = min(max(ax[a], li[a]), ui[a]) - ax[a]
            viol[a] = 1 if abs(d) > feas_tol * (1.0 + abs(ax[a])) else 0
            if viol[a]:
                n_pin += 1
    for a in range(n_in):
        if own[a]:
            n_pin += 1
    for b in range(m_c):
        if inh[b] >= 0:
            n_pin += 1
    q = p
    if n_pin:
        P = _mat(S, w, n_pin, n)
        a2 = 0
        # the order of the reference: the level's pinned rows in row order, then the strong
        # own rows, then the strong inherited rows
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
        for b in range(m_c):
            if inh[b] >= 0:
                _copy(P[a2], C[inh[b]])
                a2 += 1
        q = _null_update_at(fns, (Z, p, P, rank_tol, xn, xp, _rest(S, w + n_pin * n),
                                  _rest(SI, wi), fns))
    else:
        _orthogonalise(xn, Z, p, xp, _rest(S, w))
    add = 0
    for a in range(n_in):
        if not viol[a]:
            _copy(C[mc + add], Ai[a])
            clo[mc + add] = li[a]
            chi[mc + add] = ui[a]
            add += 1
    return SOLVED, q, mc + add, part


@_called_at(types.Tuple((_I, _I, _F)), _I, _MC, _VC, _VC, _VC, _VC, _VC,
            types.Array(types.int64, 2, "A"), _MC, types.float64[:, :, :, ::1],
            types.float64[:, :, :, ::1], types.int64[:, :, ::1], types.float64[:, :, ::1],
            types.float64[:, :, ::1], _I, _F, _VC, _S, _SI, _IC)
def _solve_level(i, A, lo, hi, lo_b, hi_b, beta, levels, refs, sX, sZ, sI, sC, sCb, k, damping,
                 prm, S, SI, fns):
    """Level ``i`` of the cascade in slot ``k``, from snapshot ``i`` to snapshot ``i + 1``: its
    bounds blended towards its offset cascade's solution (eq. 11/17) when it still has freedom
    (status ``NEED_REF`` when that solution is not known yet), then the closed form, the
    inheritance of a satisfied inequality-only level or the level QP, in that order of
    preference. ``levels`` is the cascade's part of the level table (row starts, offset index,
    and written: the freedom entering the level, whether it was solved). Returns (status, the
    offset needed, the fraction of a step the damping withheld)."""
    n = A.shape[1]
    r0 = levels[0, i]
    r1 = levels[0, i + 1]
    # the state after level i starts as a copy of the state before it
    _copy_snapshot(sX, sZ, sI, sC, sCb, k, i, k, i + 1)
    p = sI[0, k, i]
    levels[2, i] = p
    levels[3, i] = 0
    ref = levels[1, i]
    if p == 0 or ref < 0:
        for a in range(r0, r1):
            lo_b[a] = lo[a]
            hi_b[a] = hi[a]
    elif refs[ref, n] == 0.0:
        return NEED_REF, ref, 0.0
    else:
        _blend_bounds(A, lo, hi, beta, refs[ref], r0, r1, lo_b, hi_b)
    if p == 0:
        return SOLVED, -1, 0.0
    n_eq = 0
    n_in = 0
    for a in range(r0, r1):
        if lo_b[a] == hi_b[a]:
            n_eq += 1
        elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
            n_in += 1
    if n_eq == 0 and n_in == 0:
        return SOLVED, -1, 0.0
    levels[3, i] = 1
    x = sX[0, k, i + 1]
    xp = sX[1, k, i + 1]
    Z = sZ[k, i + 1]
    C = sC[k]
    clo = sCb[0, k]
    chi = sCb[1, k]
    mc = sI[1, k, i]
    Ae = _mat(S, 0, n_eq, n)
    w = n_eq * n
    be = _vec(S, w, n_eq)
    w += n_eq
    Ai = _mat(S, w, n_in, n)
    w += n_in * n
    li = _vec(S, w, n_in)
    w += n_in
    ui = _vec(S, w, n_in)
    w += n_in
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
    y = _vec(S, w, p)
    w += p
    _zero(y)
    withheld = 0.0
    if n_in == 0:
        accepted, q, withheld = _closed_form(Ae, be, y, x, xp, Z, p, C, clo, chi, mc, damping,
                                             prm, _rest(S, w), SI, fns)
        if accepted:
            sI[0, k, i + 1] = q
            return SOLVED, -1, withheld
    elif n_eq == 0:
        if _inherit_if_satisfied(Ai, li, ui, x, C, clo, chi, mc, prm[PRM_FEAS_TOL], _rest(S, w)):
            sI[1, k, i + 1] = mc + n_in
            return SOLVED, -1, 0.0
    st, q, mc_now, part = _level_by_qp(A, lo_b, hi_b, r0, r1, Ae, be, Ai, li, ui, y, x, xp, Z, p,
                                       C, clo, chi, mc, damping, prm, _rest(S, w), SI, fns)
    if st == SOLVED:
        sI[0, k, i + 1] = q
        sI[1, k, i + 1] = mc_now
    return st, -1, max(withheld, part)


@njit(cache=True, _nrt=False)
def _finish(sX, sZ, sI, sC, sCb, k, L, x_out, prm, S, SI, fns):
    """The minimum-norm finish of the cascade in slot ``k`` after its ``L`` levels: ``x_out`` =
    ``x_p`` when it satisfies the inherited rows, else their minimum-norm point (else, with no
    freedom left, the last level's solution). Returns the status."""
    _copy(x_out, sX[0, k, L])
    p = sI[0, k, L]
    if p == 0:
        return SOLVED
    mc = sI[1, k, L]
    xp = sX[1, k, L]
    C = sC[k]
    clo = sCb[0, k]
    chi = sCb[1, k]
    if _feasible(C, clo, chi, mc, xp, prm[PRM_FEAS_TOL]):
        _copy(x_out, xp)
        return SOLVED
    if _min_norm_point(xp, sZ[k, L], p, C, clo, chi, mc, prm, S, SI, fns, x_out):
        return SOLVED
    return UNSETTLED


# run_program's call of a level, by address (_at): built once, in its own library
_solve_level_at = _at("_solve_level")


# ------------------------------------------------------------------ the entry
@njit(cache=True, _nrt=False)
def run_program(rows, bounds, level_table, row_map, offsets, xs, meta, shared, offset_of, roots,
                sX, sZ, sI, sC, sCb, prm, out, M, h, tau_max, torque, S, SI, fns):
    """Every cascade a tick needs, in one call: the kernel's one entry (a
    :class:`~hqp_bench.transition.program.TickProgram`, or the one-cascade program of
    :meth:`~hqp_bench.kernels.workspace.Workspace.run`); its tables are those of the module
    docstring.

    The cascades of ``roots`` are solved, and those they turn out to need (:func:`_start_of`:
    where each starts). A cascade runs from its hard rows (:func:`_hard_snapshot`) or a
    snapshot, level by level (:func:`_solve_level`), to its finish (:func:`_finish`); it stops
    where a blended level that still has freedom needs its offset cascade, which is solved
    first (a stack, not recursion), and resumes from its own snapshot. An offset not in the
    program (``offset_of`` −1) ends the call with status ``NEED_REF``.

    A cascade of reference weight ``w < 1`` (``meta[c, META_WEIGHT_SLOT]``) is damped near a
    rank loss with ``Λ² = λ_max² (1 - w)``, the others with ``prm[PRM_BLEND_DAMPING]`` (the
    blended cascade of a transition; 0 outside one; :mod:`hqp_bench.qp.damping`).

    ``out`` = status, cascade, level, level solves (summed over the cascades), cascade runs,
    offset needed (NEED_REF), then one flag per cascade (solved). The first 4 C + 1 ints of
    ``SI`` hold this function's bookkeeping (the level each cascade has reached, the offset it
    waits for, solved flags, the stack of cascades). With dynamics (``M`` (n, n), else 0 × 0),
    once a one-root program is solved ``torque[0]`` = its q̈ and ``torque[1]`` = ``M q̈ + h``,
    clipped to ``±τ_max`` if given (:func:`_torque`); with a third row, ``torque[2, 0]`` = the
    largest ``|τ_i| / τ_max,i`` of the reference cascades solved (:func:`_reference_excess`)
    and ``torque[2, 1]`` the largest fraction of a least-squares step the damping withheld.
    """
    NC = meta.shape[0]
    mh = meta[0, META_HARD_ROWS]
    hr0 = meta[0, META_HARD_START]
    withheld = 0.0  # the largest fraction of a step the damping withheld this call
    reached = _vec(SI, 0, NC)
    pending = _vec(SI, NC, NC)
    done = _vec(SI, 2 * NC, NC)
    stk = _vec(SI, 3 * NC, NC + 1)
    SI = _rest(SI, 4 * NC + 1)
    _ifill(reached, -1)
    _ifill(pending, -1)
    _ifill(done, 0)
    bad = _begin_call(rows, bounds, meta, M, h, tau_max, out)
    if bad >= 0:  # the tick's rows as written (nothing checks them)
        out[0] = BAD_ROWS
        out[2] = bad
        return
    for ri in range(roots.shape[0]):
        top = 0
        stk[top] = roots[ri]
        top += 1
        while top > 0:
            c = stk[top - 1]
            if done[c]:
                top -= 1
                continue
            src_k, src_j, j0 = _start_of(c, rows, bounds, prm, row_map, meta, offsets, offset_of,
                                         shared, xs, reached, pending)
            cr0 = meta[c, META_FIRST_ROW]
            cm = meta[c, META_ROWS]
            l0 = meta[c, META_FIRST_LEVEL]
            L = meta[c, META_LEVELS]
            f0 = meta[c, META_FIRST_REF]
            k = meta[c, META_SLOT]
            levels = level_table[:, l0:l0 + L + 1]
            w_c = _ref_weight(prm, meta, c)
            damping = (prm[PRM_DAMPING] * (1.0 - max(w_c, 0.0)) if w_c < 1.0
                       else prm[PRM_BLEND_DAMPING])
            st = SOLVED
            at = -1
            need = -1
            solves = 0
            if src_k < 0:
                j0 = 0
                st, solves = _hard_snapshot(rows[hr0:hr0 + mh], bounds[0][hr0:hr0 + mh],
                                            bounds[1][hr0:hr0 + mh], w_c, sX, sZ, sI, sC, sCb, k,
                                            prm, S, SI, fns)
            elif src_k != k or src_j != j0:
                _copy_snapshot(sX, sZ, sI, sC, sCb, src_k, src_j, k, j0)
            for i in range(j0, L):
                if st != SOLVED:
                    break
                st, need, part = _solve_level_at(fns, (
                    i, rows[cr0:cr0 + cm], bounds[0][cr0:cr0 + cm], bounds[1][cr0:cr0 + cm],
                    bounds[3][cr0:cr0 + cm], bounds[4][cr0:cr0 + cm], bounds[2][cr0:cr0 + cm],
                    levels, offsets[f0:f0 + meta[c, META_REFS]], sX, sZ, sI, sC, sCb, k,
                    damping, prm, S, SI, fns))
                withheld = max(withheld, part)
                solves += levels[3, i]
                at = i
            if st == SOLVED:
                at = L
                st = _finish(sX, sZ, sI, sC, sCb, k, L, xs[c], prm, S, SI, fns)
            out[3] += solves
            out[4] += 1
            if st == NEED_REF:
                reached[c] = at
                pending[c] = need
                oc = offset_of[f0 + need]
                if oc < 0:  # an offset the caller supplies: say which, and stop
                    out[0] = NEED_REF
                    out[1] = c
                    out[2] = at
                    out[5] = need
                    return
                if not done[oc]:
                    if top > NC:  # a cycle of offsets cannot come from a spec; refuse it
                        out[0] = NUMERICAL
                        out[1] = c
                        return
                    stk[top] = oc
                    top += 1
            elif st == SOLVED:
                reached[c] = L
                done[c] = 1
                out[6 + c] = 1
                top -= 1
            else:
                out[0] = st
                out[1] = c
                out[2] = at
                return
    if M.shape[0] and roots.shape[0] == 1:
        _torque(M, h, tau_max, xs[roots[0]], torque, out)
    if M.shape[0] and tau_max.shape[0] and torque.shape[0] > 2:
        torque[2, 0] = _reference_excess(M, h, tau_max, xs, meta, prm, out)
    if torque.shape[0] > 2 and torque.shape[1] > 1:
        torque[2, 1] = withheld


@njit(cache=True, _nrt=False)
def _reference_excess(M, h, tau_max, xs, meta, prm, out):
    """The largest ``|M x + h|_i / τ_max_i`` over the reference cascades (weight below 1)
    solved this call, 0 if none: above 1, a reference went beyond the real torque limits
    (:class:`~hqp_bench.control.controller.ReferenceUse`)."""
    n = h.shape[0]
    best = 0.0
    for c in range(meta.shape[0]):
        if out[6 + c] == 0 or _ref_weight(prm, meta, c) >= 1.0:
            continue
        x = xs[c]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * x[j]
            r = abs(acc + h[i]) / tau_max[i]
            if r > best:
                best = r
    return best


@njit(cache=True, _nrt=False)
def _torque(M, h, tau_max, x, tq, out):
    """``tq[0] = x``, ``tq[1] = M x + h`` (eq. 6), clipped to ``±τ_max`` if given;
    ``out[0] = NON_FINITE`` if either is not finite (see :func:`run_program`, which calls it;
    the controller calls it too, for a q̈ the program does not form)."""
    n = h.shape[0]
    clip = tau_max.shape[0] > 0
    ok = True
    for i in range(n):
        tq[0, i] = x[i]
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * x[j]
        v = acc + h[i]
        if clip:
            v = min(v, tau_max[i])
            v = max(v, -tau_max[i])
        tq[1, i] = v
        if not (np.isfinite(x[i]) and np.isfinite(v)):
            ok = False
    if not ok:
        out[0] = NON_FINITE
