"""Edge cases of ``hqp_bench.qp.hqp`` against the independent reference in ``reference_hqp.py``:
the solution's fields and failure status, a single level, no levels (with and without hard
rows), a level of free rows, a level without freedom, duplicated rows, and the min-norm
factorisation against the pseudo-inverse. The random hierarchies, hard rows, warm starts and
added lower levels are in ``test_hqp.py`` (its helpers and tolerance are imported from there).
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP, HQPStatus, Level
from hqp_bench.qp.reference import ReferenceCore
from test_hqp import TOL, compare, fail_if_any, mixed_problem, report, scale, solve


def test_solution_fields():
    # n = 5: a feasible 2-row equality task, then a box task that is partly violated
    A0 = np.array([[1.0, 0.0, 0.0, 0.0, 1.0], [0.0, 1.0, 1.0, 0.0, 0.0]])
    A1 = np.eye(5)
    lv = [Level(A=A0, lower=np.array([1.0, -1.0]), upper=np.array([1.0, -1.0]), name="task"),
          Level(A=A1, lower=np.full(5, 0.1), upper=np.full(5, 0.2), name="box")]
    sol = HierarchicalQP(5).solve(lv)
    assert isinstance(sol.status, HQPStatus)
    assert int(HQPStatus.SOLVED) == 0 and sol.status == HQPStatus.SOLVED
    assert bool(sol.ok) is True
    assert isinstance(sol.n_qp, int) and not isinstance(sol.n_qp, bool) and sol.n_qp >= 0
    assert np.asarray(sol.x).shape == (5,)
    assert len(sol.slacks) == 2
    assert [np.asarray(w).shape for w in sol.slacks] == [(2,), (5,)]
    ref_x, ref_w = R.solve_lexicographic([(A0, [1.0, -1.0], [1.0, -1.0]),
                                          (A1, np.full(5, 0.1), np.full(5, 0.2))])
    np.testing.assert_allclose(sol.x, ref_x, atol=TOL)
    for w, wr in zip(sol.slacks, ref_w):
        np.testing.assert_allclose(w, wr, atol=TOL)


def test_failure_status_is_consistent():
    hard = Level(A=np.array([[1.0, 0.0], [1.0, 0.0]]), lower=np.array([1.0, -np.inf]),
                 upper=np.array([np.inf, 0.0]))
    sol = HierarchicalQP(2).solve([Level(A=np.eye(2), lower=np.zeros(2), upper=np.zeros(2))],
                                  hard=hard)
    assert isinstance(sol.status, HQPStatus) and sol.status != HQPStatus.SOLVED
    assert bool(sol.ok) is False
    assert isinstance(sol.n_qp, int) and sol.n_qp >= 0


def test_single_level():
    failures = []
    rng = np.random.default_rng(50_100)
    for i in range(40):
        n = int(rng.integers(3, 11))
        m = int(rng.integers(1, n + 3))
        A = rng.normal(size=(m, n))
        if i % 2 == 0:  # equality: min-norm least squares
            b = rng.normal(size=m)
            x_exact = np.linalg.lstsq(A, b, rcond=None)[0]
            p = R.Problem(n, [(A, b, b.copy())], None, {"single", "equality"}, i)
            sol = solve(p)
            if not (sol.ok and np.max(np.abs(sol.x - x_exact)) <= TOL * scale(x_exact)):
                failures.append(report(p, "single equality level != lstsq", sol))
            continue
        p = R.Problem(n, [(A, *np.sort(rng.normal(size=(2, m)) * 2, axis=0))], None,
                      {"single", "box"}, i)
        ref = R.reference_solution(p)
        if ref.well_conditioned:
            sol = solve(p)
            msgs = compare(p, ref, sol)
            if msgs:
                failures.append(report(p, "; ".join(msgs), sol, ref))
    fail_if_any(failures, 40, "single level")


def test_no_levels():
    sol = HierarchicalQP(4).solve([])
    assert sol.ok and len(sol.slacks) == 0
    np.testing.assert_allclose(sol.x, 0.0, atol=1e-12)


def test_no_levels_hard_only_gives_min_norm_feasible_point():
    # analytic: x0 + x1 >= 2  ->  x = (1, 1, 0, 0)
    hard = Level(A=np.array([[1.0, 1.0, 0.0, 0.0]]), lower=np.array([2.0]),
                 upper=np.array([np.inf]))
    sol = HierarchicalQP(4).solve([], hard=hard)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [1.0, 1.0, 0.0, 0.0], atol=TOL)
    failures = []
    rng = np.random.default_rng(50_200)
    for i in range(30):
        n = int(rng.integers(3, 11))
        A, lo, hi = R.random_hard(rng, n, with_equality=i % 3 == 0)
        shift = A @ rng.normal(size=n)  # move the feasible set away from the origin
        p = R.Problem(n, [], (A, lo + shift, hi + shift), {"hard_only"}, i)
        ref = R.reference_solution(p)
        sol = solve(p)
        msgs = compare(p, ref, sol) if ref.well_conditioned else []
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol, ref))
    fail_if_any(failures, 30, "hard only")


def test_level_of_free_rows_has_no_effect():
    failures = []
    for seed in range(50_300, 50_340):
        p = mixed_problem(seed)
        rng = np.random.default_rng(seed)
        m = int(rng.integers(1, 4))
        free = (rng.normal(size=(m, p.n)), np.full(m, -np.inf), np.full(m, np.inf))
        pos = int(rng.integers(len(p.levels) + 1))
        q = R.Problem(p.n, p.levels[:pos] + [free] + p.levels[pos:], p.hard, p.tags, seed)
        sp, sq = solve(p), solve(q)
        ok = sp.ok and sq.ok
        msgs = []
        if ok:
            if np.max(np.abs(sp.x - sq.x)) > TOL * scale(sp.x):
                msgs.append("x changed")
            if np.max(np.abs(sq.slacks[pos]), initial=0.0) != 0.0 or \
                    np.asarray(sq.slacks[pos]).shape != (m,):
                msgs.append(f"free level slack {sq.slacks[pos]}")
            others = sq.slacks[:pos] + sq.slacks[pos + 1:]
            for k, (a, b) in enumerate(zip(sp.slacks, others)):
                if np.max(np.abs(np.asarray(a) - b), initial=0.0) > TOL * scale(a):
                    msgs.append(f"level {k} slack changed")
        elif sp.ok != sq.ok:
            msgs.append(f"status {sp.status!r} -> {sq.status!r}")
        if msgs:
            failures.append(report(q, f"free level at {pos}: " + "; ".join(msgs), sq))
    fail_if_any(failures, 40, "free level")


def test_level_without_freedom_gets_its_residual():
    failures = []
    rng = np.random.default_rng(50_400)
    for i in range(40):
        n = int(rng.integers(3, 11))
        J = rng.normal(size=(n, n))
        x_star = rng.normal(size=n)
        b = J @ x_star
        lower = mixed_problem(50_400 + i, n=n).levels
        p = R.Problem(n, [(J, b, b.copy())] + lower, None, {"determined"}, i)
        sol = solve(p)
        msgs = []
        if not sol.ok:
            msgs.append(f"status {sol.status!r}")
        else:
            if np.max(np.abs(sol.x - x_star)) > TOL * scale(x_star):
                msgs.append("x is not J^-1 b")
            for k, ((A, lo, hi), w) in enumerate(zip(lower, sol.slacks[1:])):
                expect = R.slack_of(A, lo, hi, x_star)
                if np.max(np.abs(np.asarray(w) - expect), initial=0.0) > TOL * scale(A @ x_star):
                    msgs.append(f"level {k + 1}: slack is not the residual at x*")
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol))
    fail_if_any(failures, 40, "level without freedom")


def test_duplicated_rows():
    # conflicting duplicates at one level: a x = 1 and a x = 3 -> a x = 2, w = (-1, +1)
    a = np.array([1.0, 2.0, -1.0])
    lvl = Level(A=np.vstack([a, a]), lower=np.array([1.0, 3.0]), upper=np.array([1.0, 3.0]))
    sol = HierarchicalQP(3).solve([lvl])
    assert sol.ok
    np.testing.assert_allclose(sol.x, a * 2.0 / (a @ a), atol=TOL)
    np.testing.assert_allclose(sol.slacks[0], [-1.0, 1.0], atol=TOL)
    # duplicating every row of a feasible top level changes nothing
    failures = []
    for seed in range(50_500, 50_540):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(3, 11))
        J = rng.normal(size=(int(rng.integers(1, n)), n))
        b = J @ rng.normal(size=n)
        lower = mixed_problem(seed, n=n).levels
        p = R.Problem(n, [(J, b, b.copy())] + lower, None, {"dup_top"}, seed)
        q = R.Problem(n, [(np.vstack([J, J]), np.r_[b, b], np.r_[b, b])] + lower, None,
                      {"dup_top"}, seed)
        sp, sq = solve(p), solve(q)
        if not (sp.ok and sq.ok) or np.max(np.abs(sp.x - sq.x)) > TOL * scale(sp.x):
            failures.append(report(q, "duplicating the rows of a feasible level changed x", sq))
    fail_if_any(failures, 40, "duplicated rows")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000), m=st.integers(1, 9), p=st.integers(1, 9),
       drop=st.integers(0, 3), scale_exp=st.integers(-3, 3))
def test_min_norm_factorisation_matches_the_pseudo_inverse(seed, m, p, drop, scale_exp):
    """QR when provably well conditioned, SVD otherwise: the min-norm least-squares point and
    an orthonormal basis of the null space, rank deficiency included."""
    rng = np.random.default_rng(seed)
    k = max(min(m, p) - drop, 0)
    B = (rng.normal(size=(m, k)) @ rng.normal(size=(k, p)) if k else np.zeros((m, p)))
    B *= 10.0 ** scale_exp
    s = np.linalg.svd(B, compute_uv=False)
    rank = int(np.count_nonzero(s > 1e-9 * max(1.0, s[0])))
    assume(rank == 0 or s[rank - 1] > 1e-6 * max(1.0, s[0]))  # a clear rank gap
    r = rng.normal(size=m)
    solver = ReferenceCore(p)
    f = solver._factorise(B)
    y, null = f.solve(r), f.null
    cond = s[0] / s[rank - 1] if rank else 1.0
    y_ref = np.linalg.pinv(B, rcond=1e-9) @ r if rank else np.zeros(p)
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-10 * cond * max(1.0, np.abs(y_ref).max()))
    assert null.shape == (p, p - rank)
    np.testing.assert_allclose(null.T @ null, np.eye(p - rank), atol=1e-10)
    np.testing.assert_allclose(B @ null, 0.0, atol=1e-9 * max(1.0, s[0]))
    if rank < min(m, p):
        assert solver._factorise(B).kind in ("svd", "empty")  # QR never decides a rank loss
