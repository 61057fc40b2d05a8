"""``HierarchicalQP.prepare``: a cascade built once and solved again as its numbers change
(``hqp_bench.qp.prepared``). It must give what ``HierarchicalQP.solve`` gives on the same
levels (the same kernel call: to the bit), follow every ``update``, and refuse bad input by
naming the level."""

from __future__ import annotations

import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP, Level


def _levels(problem):
    return [Level(A, lo, hi, f"L{k}") for k, (A, lo, hi) in enumerate(problem.levels)]


def _hard(problem):
    return None if problem.hard is None else Level(*problem.hard, "hard")


@pytest.mark.parametrize("core", ["compiled", "reference"])
def test_prepared_solves_equal_solve_along_a_sequence(core):
    """Along slowly varying mixed problems of one shape (with torque-limit-like hard rows),
    each step written by update(): the same x, slacks, status and level solves as solve() of
    fresh levels (bit for bit), and the same steps handed to the reference core."""
    rng = np.random.default_rng(7)
    for seed in range(4):
        seq = R.random_sequence(rng, steps=40, n=7, seed=seed)
        first = seq[0]
        hqp = HierarchicalQP(first.n, core=core)
        prepared = hqp.prepare(_levels(first), _hard(first))
        fresh = HierarchicalQP(first.n, core=core)
        for problem in seq:
            for k, (A, lo, hi) in enumerate(problem.levels):
                prepared.update(k, A=A, lower=lo, upper=hi)
            if problem.hard is not None:
                prepared.update("hard", *problem.hard)
            got = prepared.solve()
            want = fresh.solve(_levels(problem), _hard(problem))
            assert got.status == want.status, seed
            assert got.n_qp == want.n_qp and got.freedom == want.freedom
            assert np.array_equal(got.x, want.x), (seed, np.abs(got.x - want.x).max())
            assert len(got.slacks) == len(want.slacks)
            for a, b in zip(got.slacks, want.slacks):
                np.testing.assert_allclose(a, b, atol=1e-12)
            assert hqp.n_reference == fresh.n_reference


def test_update_by_name_and_target_follows_the_numbers():
    rng = np.random.default_rng(3)
    n = 7
    A1, A2 = rng.normal(size=(3, n)), rng.normal(size=(2, n))
    hqp = HierarchicalQP(n)
    prepared = hqp.prepare([Level.equality(A1, np.zeros(3), "ee"),
                            Level.equality(A2, np.zeros(2), "posture")])
    before = prepared.solve().x
    target = rng.normal(size=3)
    prepared.update("ee", target=target)
    after = prepared.solve()
    np.testing.assert_allclose(A1 @ after.x, target, atol=1e-9)
    assert not np.allclose(before, after.x)
    want = hqp.solve([Level.equality(A1, target, "ee"), Level.equality(A2, np.zeros(2), "posture")])
    assert np.array_equal(after.x, want.x)


def test_prepared_copies_its_levels():
    n = 4
    A = np.eye(n)
    b = np.ones(n)
    prepared = HierarchicalQP(n).prepare([Level.equality(A, b, "all")])
    b[:] = 5.0  # the caller's array changes; the prepared problem does not
    np.testing.assert_allclose(prepared.solve().x, np.ones(n), atol=1e-12)


@pytest.mark.parametrize("core", ["compiled", "reference"])
def test_bad_updates_name_the_level(core):
    n = 5
    hqp = HierarchicalQP(n, core=core)
    prepared = hqp.prepare([Level.equality(np.eye(n), np.zeros(n), "ee")],
                           Level(np.eye(n), -np.ones(n), np.ones(n), "limits"))
    with pytest.raises(ValueError, match=r"level 'ee': A has shape \(3, 5\)"):
        prepared.update("ee", A=np.zeros((3, n)))
    with pytest.raises(ValueError, match="no level named 'elbow'"):
        prepared.update("elbow", target=np.zeros(n))
    with pytest.raises(ValueError, match="out of range"):
        prepared.update(3, target=np.zeros(n))
    with pytest.raises(ValueError, match="target, or lower/upper"):
        prepared.update(0, target=np.zeros(n), lower=np.zeros(n))
    prepared.update(0, target=np.full(n, np.nan))
    with pytest.raises(ValueError, match="ee"):
        prepared.solve()
    prepared.update(0, target=np.zeros(n))
    prepared.update("hard", lower=np.ones(n), upper=-np.ones(n))  # crossed
    with pytest.raises(ValueError, match="hard"):
        prepared.solve()
    no_hard = hqp.prepare([Level.equality(np.eye(n), np.zeros(n), "ee")])
    with pytest.raises(ValueError, match="no hard rows"):
        no_hard.update("hard", lower=np.zeros(n))
