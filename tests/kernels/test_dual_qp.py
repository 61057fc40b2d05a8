"""The kernel's dual active-set QP (hqp_bench/kernels/dual_qp.py) against quadprog, and the
large inequality hierarchies of ``bench --scaling`` that it keeps in the kernel (issue 35)."""

from __future__ import annotations

import numpy as np
import pytest

quadprog = pytest.importorskip("quadprog")

from hqp_bench.kernels import build  # noqa: E402

NONE = 1e20  # a bound the kernel reads as none


@pytest.fixture(scope="module")
def dual_qp():
    try:
        build.load()
    except build.CoreUnavailable as exc:  # pragma: no cover - numba missing
        pytest.skip(str(exc))
    from hqp_bench.kernels import dual_qp as module
    return module


def solve(dual_qp, H, g, C, lo, hi, lo_t=None, hi_t=None):
    nv, m = H.shape[0], C.shape[0]
    y = np.zeros(nv)
    act_row = np.zeros(nv + 1, dtype=np.int64)
    act_sign = np.zeros(nv + 1, dtype=np.int64)
    u = np.zeros(nv + 1)
    S = np.zeros(4 * nv * nv + 4 * nv + m + 16)
    SI = np.zeros(m + 1, dtype=np.int64)
    q = dual_qp._dual_active_set(np.ascontiguousarray(H), g, np.ascontiguousarray(C), lo, hi,
                                 lo if lo_t is None else lo_t, hi if hi_t is None else hi_t,
                                 S, SI, y, act_row, act_sign, u)
    return q, y, act_row[:max(q, 0)], act_sign[:max(q, 0)], u[:max(q, 0)]


def random_qp(rng, min_eig=1e-6):
    n = int(rng.integers(1, 16))
    m = int(rng.integers(1, 40))
    A = rng.standard_normal((n + int(rng.integers(0, 4)), n))
    H = A.T @ A + 10.0 ** rng.uniform(np.log10(min_eig), 0) * np.eye(n)
    g = 3.0 * rng.standard_normal(n)
    C = rng.standard_normal((m, n))
    lo = -rng.uniform(0.0, 1.0, m)
    hi = rng.uniform(0.0, 1.0, m)
    lo[rng.uniform(size=m) < 0.3] = -NONE
    hi[rng.uniform(size=m) < 0.2] = NONE
    eq = rng.uniform(size=m) < 0.1  # some equality rows (lo == hi), within reach
    lo[eq] = hi[eq] = 0.1 * rng.standard_normal(int(eq.sum()))
    return H, g, C, lo, hi


def quadprog_answer(H, g, C, lo, hi):
    """quadprog's (Goldfarb-Idnani in Fortran) answer, or None when it finds no point."""
    eq = [i for i in range(C.shape[0]) if lo[i] == hi[i]]
    rows, rhs = [C[i] for i in eq], [lo[i] for i in eq]  # quadprog's meq equality rows first
    for i in range(C.shape[0]):
        if lo[i] == hi[i]:
            continue
        if lo[i] > -NONE:
            rows.append(C[i])
            rhs.append(lo[i])
        if hi[i] < NONE:
            rows.append(-C[i])
            rhs.append(-hi[i])
    try:
        return quadprog.solve_qp(H, g, np.array(rows).T, np.array(rhs), len(eq))[0]
    except ValueError:
        return None


def test_the_dual_active_set_matches_quadprog(dual_qp):
    """400 random strictly convex QPs with one- and two-sided rows, some equalities: the same
    point as quadprog to 1e-7 where quadprog finds one, and the KKT conditions at it."""
    rng = np.random.default_rng(35)
    solved = 0
    for trial in range(400):
        H, g, C, lo, hi = random_qp(rng)
        ref = quadprog_answer(H, g, C, lo, hi)
        q, y, rows, signs, u = solve(dual_qp, H, g, C, lo, hi)
        if ref is None:
            assert q == dual_qp.INFEASIBLE, f"trial {trial}: quadprog found no point, q = {q}"
            continue
        assert q >= 0, f"trial {trial}: status {q}"
        solved += 1
        scale = 1.0 + np.abs(ref).max()
        assert np.abs(y - ref).max() <= 1e-7 * scale, f"trial {trial}"
        cy = C @ y
        assert np.all(cy >= lo - 1e-9 * (1 + np.abs(cy))) and np.all(cy <= hi + 1e-9 * (1 + np.abs(cy)))
        assert np.all(u >= -1e-9 * scale)
        grad = H @ y - g  # = Σ u_j n_j, n_j = sign_j C[row_j]
        assert np.abs(grad - (C[rows].T * signs) @ u).max() <= 1e-8 * (1 + np.abs(g).max())
    assert solved >= 300


def test_contradicting_rows_are_infeasible(dual_qp):
    H, g = np.eye(3), np.ones(3)
    C = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    q, *_ = solve(dual_qp, H, g, C, np.array([1.0, -NONE]), np.array([NONE, -1.0]))
    assert q == dual_qp.INFEASIBLE


def test_the_active_rows_end_on_their_targets(dual_qp):
    """Solved with relaxed bounds and moved to the exact ones (``lo_t``, ``hi_t``): the active
    rows hold their targets, the KKT stationarity still holds, and the point is the one
    quadprog gives for the exact bounds when the active set stays (H well conditioned here:
    near a flat direction a bound's shift of 1e-6 may move the exact answer far)."""
    rng = np.random.default_rng(36)
    moved = 0
    for trial in range(200):
        H, g, C, lo, hi = random_qp(rng, min_eig=0.1)
        eq = lo == hi
        lo_r = np.where(lo > -NONE, lo - 1e-6 * (1.0 + np.abs(lo)), lo)
        hi_r = np.where(hi < NONE, hi + 1e-6 * (1.0 + np.abs(hi)), hi)
        q, y, rows, signs, u = solve(dual_qp, H, g, C, lo_r, hi_r, lo, hi)
        if q < 0 or eq.any():
            continue
        moved += q > 0
        for r, s in zip(rows, signs):
            target = lo[r] if s > 0 else hi[r]
            assert abs(C[r] @ y - target) <= 1e-9 * (1 + abs(target)), f"trial {trial}"
        grad = H @ y - g
        assert np.abs(grad - (C[rows].T * signs) @ u).max() <= 1e-8 * (1 + np.abs(g).max())
        if np.all(u > 1e-6):  # strictly complementary: the exact problem has the same set
            ref = quadprog_answer(H, g, C, lo, hi)
            assert ref is not None and np.abs(y - ref).max() <= 1e-7 * (1 + np.abs(ref).max())
    assert moved >= 30


@pytest.mark.parametrize("n,levels", [(28, 5), (56, 5)])
def test_large_inequality_hierarchies_stay_in_the_kernel(dual_qp, n, levels):
    """The scaling bench's inequality hierarchies (a joint-limit-like level of 2n rows on top,
    some of them cutting the task levels' answer, then 6-row task levels, torque-limit-like hard
    rows): their level QPs activate tens of inherited rows, where the primal steps do not
    settle. Before the dual active set the kernel handed every such cascade to the reference
    core (and its QP backend: 10 s a solve with proxsuite at n = 56). Now: no hand-off, the
    reference core's answer (quadprog backend) to 1e-6, and the independent first-order
    certificate of tests/reference_hqp.py."""
    import reference_hqp as R

    from hqp_bench.qp.hqp import HierarchicalQP
    from hqp_bench.runs.scaling_problems import synthetic_problem

    comp = HierarchicalQP(n, core="compiled")
    ref = HierarchicalQP(n, core="reference", backend="quadprog")
    for problem in synthetic_problem(n, levels, True, variants=2):
        lv, hard = problem.levels(), problem.hard_level()
        before = comp.n_reference
        sc = comp.solve(lv, hard)
        assert comp.n_reference == before, "the kernel handed the cascade to the reference core"
        sr = ref.solve(lv, hard)
        assert sc.ok and sr.ok
        scale = 1.0 + np.abs(sr.x).max()
        assert np.abs(sc.x - sr.x).max() <= 1e-6 * scale
        cert = R.kkt_residuals([R.as_triplet(level) for level in lv], R.as_triplet(hard), sc.x)
        assert cert["hard_violation"] <= 1e-9 * scale
        assert max(cert["levels"]) <= 1e-6 and cert["min_norm"] <= 1e-6, cert


def test_the_level_qp_in_y_matches_the_slack_formulation(dual_qp):
    """``_hinge_solve`` (the level QP in y, own rows as squared distances to their bounds, the
    inherited rows' active set from the dual active set) against quadprog on the same level
    written with slack variables, min ||E0 y - e0||² + ||s||² s.t. lo_o <= A y + s <= hi_o,
    lo <= C y <= hi: the same y, and the rows it calls strong are the slack's and multipliers'
    non-zero ones. 300 random levels, own rows violated and not, inherited rows binding."""
    from hqp_bench.kernels import level_qp

    rng = np.random.default_rng(37)
    checked = strong_seen = 0
    for trial in range(300):
        p = int(rng.integers(2, 12))  # the objective of full rank in y: its optimum unique
        me, mi, mc = p + int(rng.integers(0, 4)), int(rng.integers(1, 8)), int(rng.integers(0, 12))
        E0 = rng.standard_normal((me, p))
        e0 = 3.0 * rng.standard_normal(me)
        A = rng.standard_normal((mi, p))
        lo_o, hi_o = -rng.uniform(0.0, 1.0, mi), rng.uniform(0.0, 1.0, mi)
        lo_o[rng.uniform(size=mi) < 0.3] = -NONE
        C = rng.standard_normal((mc, p))
        lo_x, hi_x = -rng.uniform(0.2, 1.0, mc), rng.uniform(0.2, 1.0, mc)
        hi_x[rng.uniform(size=mc) < 0.3] = NONE
        relax = 1e-9 * (1.0 + np.abs(lo_x)), 1e-9 * (1.0 + np.abs(hi_x))
        lo_r = np.where(lo_x > -NONE, lo_x - relax[0], lo_x)
        hi_r = np.where(hi_x < NONE, hi_x + relax[1], hi_x)
        y = np.zeros(p)
        own, inh = np.zeros(mi, dtype=np.int64), np.zeros(mc, dtype=np.int64)
        S = np.zeros(20 * (p + mi + mc) ** 2 + 1000)
        SI = np.zeros(10 * (p + mi + mc) + 100, dtype=np.int64)
        ok = level_qp._hinge_solve(E0, e0, A, lo_o, hi_o, np.ascontiguousarray(C), lo_x, hi_x,
                                   lo_r, hi_r, np.zeros(p), 1e-7, S, SI, y, own, inh)
        # the same level with slacks, strictly convex by a tiny term on y (as the kernel's δ)
        nv = p + mi
        E = np.zeros((me + mi, nv))
        E[:me, :p], E[me:, p:] = E0, np.eye(mi)
        H = E.T @ E + 1e-10 * np.eye(nv)
        g = E.T @ np.concatenate([e0, np.zeros(mi)])
        G = np.vstack([np.hstack([A, np.eye(mi)]), np.hstack([C, np.zeros((mc, mi))])])
        ref = quadprog_answer(H, g, G, np.concatenate([lo_o, lo_x]), np.concatenate([hi_o, hi_x]))
        assert ref is not None, f"trial {trial}: the level is feasible by construction"
        assert ok, f"trial {trial}: did not settle"
        checked += 1
        scale = 1.0 + np.abs(ref[:p]).max()
        assert np.abs(y - ref[:p]).max() <= 1e-6 * scale, f"trial {trial}"
        ay = A @ y
        dist = np.maximum(lo_o - ay, 0.0) + np.maximum(ay - hi_o, 0.0)
        assert np.array_equal(own.astype(bool), dist > 1e-6 * (1 + np.abs(E0.T @ e0).max())), \
            f"trial {trial}: strong own rows {own} for distances {dist}"
        cy = C @ y
        assert np.all(cy >= lo_r - 1e-9 * (1 + np.abs(cy))) and np.all(cy <= hi_r + 1e-9 * (1 + np.abs(cy)))
        strong_seen += int(own.any() or inh.any())
    assert checked == 300 and strong_seen >= 100


def test_the_reference_core_sends_levels_without_own_rows_to_the_exact_dual_backend(dual_qp):
    """The reference core's counterpart: a level with only inherited inequality rows whose
    primal steps do not settle goes to quadprog (the exact dual active set) before proxsuite,
    as the kernel's goes to its own dual active set; the answer is the compiled core's."""
    from hqp_bench.qp.hqp import HierarchicalQP
    from hqp_bench.runs.scaling_problems import synthetic_problem

    ref = HierarchicalQP(28, core="reference")  # proxsuite the main backend
    calls = []
    main = ref.reference.backend
    real_solve = main.solve

    def counted(*args, **kwargs):
        calls.append(args[0])
        return real_solve(*args, **kwargs)

    main.solve = counted
    comp = HierarchicalQP(28)
    for problem in synthetic_problem(28, 5, True, variants=2):
        sr = ref.solve(problem.levels(), problem.hard_level())
        sc = comp.solve(problem.levels(), problem.hard_level())
        assert sr.ok and np.abs(sr.x - sc.x).max() <= 1e-5 * (1.0 + np.abs(sc.x).max())
    assert ref.reference.backends.n_fallback > 0  # quadprog answered levels
    assert not calls, f"proxsuite was asked {len(calls)} times"
