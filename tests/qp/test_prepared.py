"""``HierarchicalQP.prepare``: a cascade built once and solved again as its numbers change
(``hqp_bench.qp.prepared``). It must give what ``HierarchicalQP.solve`` gives on the same
levels (the same kernel call: to the bit), whether the numbers come by ``update`` or are
written into the level views, keep each solution what it was when the numbers change again,
and refuse bad input by naming the level."""

from __future__ import annotations

import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.qp.prepared import PreparedSolution


def _levels(problem):
    return [Level(A, lo, hi, f"L{k}") for k, (A, lo, hi) in enumerate(problem.levels)]


def _hard(problem):
    return None if problem.hard is None else Level(*problem.hard, "hard")


def _assert_same(got, want, label):
    assert got.status == want.status, label
    assert got.ok == want.ok
    assert got.n_qp == want.n_qp and got.freedom == want.freedom, label
    assert got.n_backend_qp == want.n_backend_qp and got.withheld == want.withheld, label
    assert got.failed_level == want.failed_level, label
    assert np.array_equal(got.x, want.x), (label, np.abs(got.x - want.x).max())
    assert len(got.slacks) == len(want.slacks)
    for a, b in zip(got.slacks, want.slacks):
        assert np.array_equal(a, b), (label, np.abs(a - b).max())


def _by_update(prepared, problem):
    for k, (A, lo, hi) in enumerate(problem.levels):
        prepared.update(k, A=A, lower=lo, upper=hi)
    if problem.hard is not None:
        prepared.update("hard", *problem.hard)


def _by_views(prepared, problem):
    for k, (A, lo, hi) in enumerate(problem.levels):
        view = prepared.level(f"L{k}")
        view.A[:] = A
        view.lower[:] = lo
        view.upper[:] = hi
    if problem.hard is not None:
        view = prepared.level("hard")
        view.A[:], view.bounds[0], view.bounds[1] = problem.hard


@pytest.mark.parametrize("write", [_by_update, _by_views], ids=["update", "views"])
@pytest.mark.parametrize("core", ["compiled", "reference"])
def test_prepared_solves_equal_solve_along_a_sequence(core, write):
    """Along slowly varying mixed problems of one shape (with torque-limit-like hard rows;
    amp_b 0.6 moves the active sets), each step written by update() or into the level views:
    the same x, slacks, status, level solves, freedom as solve() of fresh levels (bit for
    bit), and the same steps handed to the reference core. The solutions of the earlier steps
    stay what they were (their slacks read only at the end)."""
    rng = np.random.default_rng(7)
    for seed in range(4):
        seq = R.random_sequence(rng, steps=40, amp_b=0.6, n=7, hard=seed % 2 == 0, seed=seed)
        first = seq[0]
        hqp = HierarchicalQP(first.n, core=core)
        prepared = hqp.prepare(_levels(first), _hard(first))
        fresh = HierarchicalQP(first.n, core=core)
        kept = []
        for step, problem in enumerate(seq):
            write(prepared, problem)
            got = prepared.solve()
            want = fresh.solve(_levels(problem), _hard(problem))
            assert np.array_equal(got.x, want.x), (seed, step)
            kept.append((got, want))
            assert hqp.n_reference == fresh.n_reference
        for step, (got, want) in enumerate(kept):
            _assert_same(got, want, (seed, step))
        # the kernel's answers are the light solutions (what it handed on: the reference's)
        light = sum(isinstance(g, PreparedSolution) for g, _ in kept)
        assert light == (len(seq) - hqp.n_reference if core == "compiled" else 0)
        # a solution's x is its own: changing it changes neither its slacks nor the next solve
        got = prepared.solve()
        x = got.x.copy()
        got.x[:] = 0.0
        want = fresh.solve(_levels(seq[-1]), _hard(seq[-1]))
        _assert_same(prepared.solve(), want, "after x changed")
        assert np.array_equal(x, want.x)
        for a, b in zip(got.slacks, want.slacks):
            assert np.array_equal(a, b)


def test_a_cascade_the_kernel_does_not_settle_goes_to_the_reference_core():
    """The kernel's status UNSETTLED (forced: the random cascades here are all settled):
    the reference core's answer to the numbers as they are, counted as handed on."""
    from hqp_bench.kernels.codes import UNSETTLED

    rng = np.random.default_rng(5)
    n = 7
    hqp = HierarchicalQP(n)
    A1, A2 = rng.normal(size=(3, n)), rng.normal(size=(5, n))
    hard = Level(rng.normal(size=(n, n)), -np.full(n, 5.0), np.full(n, 5.0), "torque")
    prepared = hqp.prepare([Level.equality(A1, np.zeros(3), "ee"),
                            Level(A2, -np.ones(5), np.ones(5), "box")], hard)
    kernel = prepared._entry

    def unsettled(*args):
        kernel(*args)
        args[16][0] = UNSETTLED  # out[0]

    prepared._entry = unsettled
    b = rng.normal(size=3)
    prepared.level("ee").bounds[:] = b
    got = prepared.solve()
    want = HierarchicalQP(n, core="reference").solve(
        [Level.equality(A1, b, "ee"), Level(A2, -np.ones(5), np.ones(5), "box")],
        Level(hard.A, hard.lower, hard.upper, "hard"))
    assert not isinstance(got, PreparedSolution) and hqp.n_reference == 1
    _assert_same(got, want, "handed on")


def test_level_views_are_the_kernels_tables():
    """A write into a level's views is what the next solve sees (no update() needed), for the
    levels and the hard rows; bounds[:] = b sets an equality level's both bounds."""
    rng = np.random.default_rng(11)
    n = 7
    A1, A2 = rng.normal(size=(3, n)), rng.normal(size=(4, n))
    hard = Level(rng.normal(size=(n, n)), -np.full(n, 50.0), np.full(n, 50.0), "torque")
    hqp = HierarchicalQP(n)
    prepared = hqp.prepare([Level.equality(A1, np.zeros(3), "ee"),
                            Level.equality(A2, np.zeros(4), "posture")], hard)
    ee, posture, limits = prepared.level("ee"), prepared.level(1), prepared.level("hard")
    assert prepared.level(0) is ee and ee.m == 3 and limits.m == n
    for _ in range(5):
        J1, b1, b2 = rng.normal(size=(3, n)), rng.normal(size=3), rng.normal(size=4)
        tau = rng.uniform(5.0, 50.0, size=n)
        ee.A[:] = J1
        ee.bounds[:] = b1
        posture.bounds[:] = b2
        limits.lower[:], limits.upper[:] = -tau, tau
        got = prepared.solve()
        want = hqp.solve([Level.equality(J1, b1, "ee"), Level.equality(A2, b2, "posture")],
                         Level(hard.A, -tau, tau, "hard"))
        _assert_same(got, want, "views")
        np.testing.assert_array_equal(ee.lower, b1)
        np.testing.assert_array_equal(ee.upper, b1)
    with pytest.raises(AttributeError,
                       match=r"level 'ee': A is a view .*write into it \(A\[:\] = \.\.\.\)"):
        ee.A = J1
    with pytest.raises(ValueError, match="no hard rows"):
        hqp.prepare([Level.equality(A1, np.zeros(3), "ee")]).level("hard")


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


@pytest.mark.parametrize("core", ["compiled", "reference"])
@pytest.mark.parametrize("bad, match", [
    (("ee", "A", (1, 2), np.nan), "level 'ee': A\\[1, 2\\] is nan"),
    (("posture", "A", (0, 0), np.inf), "level 'posture': A\\[0, 0\\] is inf"),
    (("posture", "lower", (2,), np.nan), "level 'posture': bound of row 2 is NaN"),
    (("ee", "upper", (1,), -5.0), "level 'ee': row 1 has lower 0.0 > upper -5.0"),
    (("hard", "upper", (4,), -np.inf), "level 'hard': row 4 has lower"),
    (("hard", "A", (3, 1), np.nan), "level 'hard': A\\[3, 1\\] is nan"),
])
def test_bad_numbers_written_into_the_views_name_the_level(core, bad, match):
    """Nothing checks a write into the views; the solve does (the kernel's check of the rows,
    then the reference's message), naming the level and the entry; the next good numbers
    solve again."""
    n = 5
    rng = np.random.default_rng(2)
    hqp = HierarchicalQP(n, core=core)
    A1, A2 = rng.normal(size=(2, n)), rng.normal(size=(3, n))
    prepared = hqp.prepare([Level.equality(A1, np.zeros(2), "ee"),
                            Level.equality(A2, np.zeros(3), "posture")],
                           Level(np.eye(n), -np.ones(n), np.ones(n), "limits"))
    good = prepared.solve()
    level, what, where, value = bad
    array = getattr(prepared.level(level), what)
    before = array[where]
    array[where] = value
    with pytest.raises(ValueError, match=match):
        prepared.solve()
    assert hqp.n_reference == 0  # bad input is not a cascade handed on
    array[where] = before
    assert np.array_equal(prepared.solve().x, good.x)


def test_a_kernel_call_out_of_scratch_is_repeated_with_larger_arenas():
    """The workspace's arenas shrunk below what the cascade needs: the kernel raises inside,
    the arenas grow, the call is repeated, and the answer is the one of solve()."""
    rng = np.random.default_rng(8)
    n = 7
    levels = [Level.equality(rng.normal(size=(4, n)), rng.normal(size=4), "a"),
              Level(rng.normal(size=(6, n)), -np.ones(6), np.ones(6), "b")]
    hard = Level(rng.normal(size=(n, n)), -np.full(n, 9.0), np.full(n, 9.0), "hard")
    hqp = HierarchicalQP(n)
    prepared = hqp.prepare(levels, hard)
    ws = hqp.workspace
    ws.scratch, ws.iscratch = np.zeros(8), np.zeros(8, dtype=np.int64)
    grown = ws.grown
    got = prepared.solve()
    assert ws.grown > grown
    _assert_same(got, HierarchicalQP(n).solve(levels, hard), "grown")
