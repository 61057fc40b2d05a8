"""The compiled core's factors of a wide level above 7 columns (``kernels.dense._wide_factor``:
the QR or the Jacobi SVD of the level's transpose, the null space applied to Z as Householder
reflectors, ``_null_apply``) against the numpy reference core (LAPACK's QR and SVD) and the
null-space recursion: full-rank, exactly rank-deficient and nearly rank-deficient levels, with
and without damping, under inequality and equality hard rows."""

from __future__ import annotations

import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP
from hqp_bench.qp.problem import HQPProblem, Level

TOL = 1e-9


def _stack(rng, n, kind):
    """Three 6-row equality levels on n variables; ``kind`` makes the second level lose rank
    exactly (a row a combination of two others) or nearly (two rows 1e-4 apart)."""
    levels = []
    for k in range(3):
        A = rng.standard_normal((6, n))
        if k == 1 and kind == "deficient":
            A[5] = 2.0 * A[0] - A[3]
        if k == 1 and kind == "near":
            A[5] = A[4] + 1e-4 * rng.standard_normal(n)
        b = rng.standard_normal(6)
        levels.append(Level(A, b, b, name=f"L{k}"))
    return levels


def _scale(x) -> float:
    return 1.0 + float(np.abs(x).max())


@pytest.mark.parametrize("n", [12, 28, 56])
@pytest.mark.parametrize("kind", ["full", "deficient", "near"])
def test_wide_levels_match_the_reference_core_and_the_recursion(n, kind):
    rng = np.random.default_rng([n, len(kind)])
    levels = _stack(rng, n, kind)
    sc = HierarchicalQP(n).solve(levels)
    sr = HierarchicalQP(n, core="reference").solve(levels)
    assert sc.ok and sr.ok and sc.freedom == sr.freedom
    rank = 5 if kind == "deficient" else 6
    assert sc.freedom[:3] == [n, n - 6, n - 6 - rank]
    np.testing.assert_allclose(sc.x, sr.x, rtol=0, atol=TOL * _scale(sr.x))
    if kind != "near":  # (the recursion's pseudo-inverse would keep the near-dependent row)
        x_ns = R.nullspace_recursion([lv.A for lv in levels], [lv.lower for lv in levels])
        np.testing.assert_allclose(sc.x, x_ns, rtol=0, atol=1e-6 * _scale(x_ns))


@pytest.mark.parametrize("n", [12, 28])
@pytest.mark.parametrize("kind", ["full", "near"])
def test_damped_wide_levels_withhold_what_the_reference_withholds(n, kind):
    rng = np.random.default_rng([n, 7, len(kind)])
    problem = HQPProblem(_stack(rng, n, kind), None, damping=0.05, band=0.05)
    sc = HierarchicalQP(n).solve_problem(problem)
    sr = HierarchicalQP(n, core="reference").solve_problem(problem)
    assert sc.ok and sr.ok and sc.freedom == sr.freedom
    assert (sr.withheld > 0.0) == (kind == "near")  # the case is what it says
    assert abs(sc.withheld - sr.withheld) <= 1e-9
    np.testing.assert_allclose(sc.x, sr.x, rtol=0, atol=TOL * _scale(sr.x))


@pytest.mark.parametrize("n", [12, 56])
def test_wide_hard_rows_equalities_and_limits(n):
    """Hard rows with equalities (the hard snapshot's null space by the wide factors) and
    two-sided limits the stack leaves alone."""
    rng = np.random.default_rng([n, 3])
    E = rng.standard_normal((4, n))
    t = rng.standard_normal(4)
    H = np.vstack([E, np.eye(n)])
    hard = Level(H, np.concatenate([t, -1e3 * np.ones(n)]),
                 np.concatenate([t, 1e3 * np.ones(n)]), name="hard")
    levels = _stack(rng, n, "deficient")
    sc = HierarchicalQP(n).solve(levels, hard)
    sr = HierarchicalQP(n, core="reference").solve(levels, hard)
    assert sc.ok and sr.ok and sc.freedom == sr.freedom
    assert sc.freedom[0] == n - 4
    np.testing.assert_allclose(E @ sc.x, t, rtol=0, atol=TOL * _scale(t))
    np.testing.assert_allclose(sc.x, sr.x, rtol=0, atol=TOL * _scale(sr.x))
