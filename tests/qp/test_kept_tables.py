"""``HierarchicalQP.solve`` on the compiled core's kept tables (``qp/compiled.py``,
``CascadeTables``): a solve of a structure seen before copies the levels' numbers into that
structure's tables and calls the kernel. Its answers must be those of tables built for every
call (``CompiledCore.keep = 0``, the path before the tables were kept) to the bit, whatever
structures come in between, whether the levels are equalities or inequalities (decided per
call, not part of the structure), with or without hard rows, damped or not; and a solution
must stay what it was when the same tables solve the next problem."""

from __future__ import annotations

import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.qp.compiled import PreparedSolution
from hqp_bench.qp.hqp import HierarchicalQP, HQPProblem, Level


def _pair(n):
    """A solver keeping its tables (the default) and one building them per call."""
    kept, built = HierarchicalQP(n), HierarchicalQP(n)
    built.compiled.keep = 0
    return kept, built


def _levels(problem):
    return [Level(A, lo, hi, f"L{k}") for k, (A, lo, hi) in enumerate(problem.levels)]


def _hard(problem):
    return None if problem.hard is None else Level(*problem.hard, "hard")


def _assert_same(got, want, label):
    assert got.status == want.status and got.ok == want.ok, label
    assert got.n_qp == want.n_qp and got.freedom == want.freedom, label
    assert got.n_backend_qp == want.n_backend_qp and got.withheld == want.withheld, label
    assert got.failed_level == want.failed_level, label
    assert np.array_equal(got.x, want.x, equal_nan=True), (label, np.abs(got.x - want.x).max())
    assert len(got.slacks) == len(want.slacks), label
    for a, b in zip(got.slacks, want.slacks):
        assert np.array_equal(a, b, equal_nan=True), (label, np.abs(a - b).max())


def test_random_hierarchies_answer_as_tables_built_per_call():
    """Random mixed hierarchies (equality and inequality levels, with and without hard rows)
    and equality stacks of every size the generators draw, each solved twice in a row (the
    second a hit on its own tables) and the solutions compared at the end: every one the same
    as the per-call tables' (x, slacks, counts, freedom, status) to the bit."""
    rng = np.random.default_rng(35)
    pairs: dict[int, tuple] = {}
    kept_solutions = []
    hits = 0
    for i in range(160):
        if i % 4 == 3:
            Js, xds, n = R.random_equality_stack(rng, consistent=i % 8 == 3)
            problem = R.Problem(n, [(J, xd, xd) for J, xd in zip(Js, xds)])
        else:
            problem = R.random_mixed_problem(rng, hard=i % 2 == 0)
        kept, built = pairs.setdefault(problem.n, _pair(problem.n))
        for _ in range(2):
            before = len(kept.compiled._tables)
            got = kept.solve(_levels(problem), _hard(problem))
            hits += len(kept.compiled._tables) == before
            kept_solutions.append((got, built.solve(_levels(problem), _hard(problem)), i))
        assert kept.n_reference == built.n_reference, i
    for got, want, i in kept_solutions:
        _assert_same(got, want, i)
    assert hits >= 160  # every second solve reused its tables
    assert sum(isinstance(g, PreparedSolution) for g, _, _ in kept_solutions) > 200


def test_alternating_structures_and_kinds_never_read_stale_tables():
    """Three slowly varying sequences solved in turn through one solver: two of the same
    structure (row counts) whose levels swap kinds (equality / inequality, and the sequence's
    bounds move the active sets), one of another structure without hard rows; then more
    structures than the core keeps, cycled, and damped solves of a kept structure between
    undamped ones. A table left from another problem, an old header or a row kind kept from
    the last call would show in x or the slacks."""
    n = 7
    rng = np.random.default_rng(3)
    kept, built = _pair(n)
    base = R.random_sequence(rng, steps=30, amp_b=0.6, n=n, K=3, hard=True, seed=1)
    other = R.random_sequence(rng, steps=30, amp_b=0.6, n=n, K=2, hard=False, seed=2)

    def swapped(p):  # the same row counts, each level's kind swapped
        levels = []
        for A, lo, hi in p.levels:
            if np.array_equal(lo, hi):
                levels.append((A, lo - 0.3, hi + 0.3))
            else:
                mid = np.where(np.isfinite(lo), lo, hi - 1.0)
                levels.append((A, mid, mid.copy()))
        return R.Problem(p.n, levels, p.hard)

    out = []
    for step in range(30):
        for problem in (base[step], swapped(base[step]), other[step]):
            out.append((kept.solve(_levels(problem), _hard(problem)),
                        built.solve(_levels(problem), _hard(problem)), step))
    assert len(kept.compiled._tables) == 2  # base and its swapped twin share their tables
    # more structures than are kept, in turn: each one built again after it went
    shapes = [R.random_mixed_problem(rng, n=n, K=2 + k % 3, hard=k % 2 == 0, seed=100 + k)
              for k in range(kept.compiled.keep + 3)]
    for _ in range(3):
        for problem in shapes:
            out.append((kept.solve(_levels(problem), _hard(problem)),
                        built.solve(_levels(problem), _hard(problem)), "cycled"))
    assert len(kept.compiled._tables) <= kept.compiled.keep
    # damping (the header's slots) of a kept structure, on and off, with a level near a rank
    # loss (two rows 1 % apart: damped in a band of 0.05, not in one of 0.001)
    withheld = []
    for step in range(10):
        J = rng.normal(size=(3, n))
        J[2] = J[1] + 0.01 * rng.normal(size=n)
        near = R.Problem(n, [(J, *[rng.normal(size=3)] * 2)] + base[step].levels[1:],
                         base[step].hard)
        for p in (base[step], near):
            for damping, band in ((0.0, 0.0), (1e-2, 0.05), (0.0, 0.0), (1e-2, 0.001),
                                  (3e-3, 0.05)):
                problem = HQPProblem(_levels(p), _hard(p), damping, band)
                again = HQPProblem(_levels(p), _hard(p), damping, band)
                got = kept.solve_problem(problem)
                out.append((got, built.solve_problem(again), ("damped", damping, band)))
                withheld.append(got.withheld)
    assert max(withheld) > 0.1  # the damping did act
    for got, want, label in out:
        _assert_same(got, want, label)
    assert kept.n_reference == built.n_reference


@pytest.mark.parametrize("layout", ["fortran", "strided", "offset"])
def test_levels_of_any_memory_layout_get_their_own_slacks(layout):
    """A Level keeps the caller's array as it is: a Fortran-ordered or strided A multiplies
    by another path than the tables' C-ordered copy (its last bits differ), so such a level's
    slacks come from its own A (as before); a C-ordered A at any offset in a buffer gives the
    tables' product."""
    rng = np.random.default_rng(9)
    n = 9
    kept, built = _pair(n)
    for it in range(40):
        levels = []
        for k, m in enumerate((3, 5, 4)):
            A = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-3, 3)
            if layout == "fortran":
                A = np.asfortranarray(A)
            elif layout == "strided":
                A = np.repeat(A, 2, axis=1)[:, ::2]  # every other column of a wider array
            else:
                off = int(rng.integers(1, 6))
                A = np.concatenate([np.zeros(off), A.ravel()])[off:].reshape(m, n)
            b = rng.normal(size=m)
            levels.append(Level(A, b - 1.0, b + 1.0) if k == 1 else Level.equality(A, b))
        hard = Level(rng.normal(size=(n, n)), -np.full(n, 30.0), np.full(n, 30.0))
        handed = kept.n_reference
        got, want = kept.solve(levels, hard), built.solve(levels, hard)
        _assert_same(got, want, (layout, it))
        by_kernel = kept.n_reference == handed
        assert isinstance(got, PreparedSolution) == (layout == "offset" and by_kernel)


def test_bad_numbers_are_named_by_level_and_do_not_stay_in_the_tables():
    """A NaN in a level or crossed bounds are named by Level's check, before any table; rows
    that skip the check (``Level.trusted``, the library's own) go where they went before (the
    kernel refuses them, the reference core answers) with the same answer, and the next good
    numbers of the same structure solve as before, to the bit."""
    n = 5
    rng = np.random.default_rng(2)
    A1, A2 = rng.normal(size=(2, n)), rng.normal(size=(3, n))
    box = -np.ones(3), np.ones(3)
    limits = Level(np.eye(n), -np.ones(n), np.ones(n), "limits")
    good = [Level.equality(A1, rng.normal(size=2), "ee"), Level(A2, *box, "box")]
    bad = A2.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"level 'box': A\[1, 2\] is nan"):
        Level(bad, *box, "box")
    with pytest.raises(ValueError, match="level 'ee': bound of row 1 is NaN"):
        Level.equality(A1, np.array([0.0, np.nan]), "ee")
    with pytest.raises(ValueError, match="level 'limits': row 0 has lower 1.0 > upper -1.0"):
        Level(np.eye(n), np.ones(n), -np.ones(n), "limits")
    kept, built = _pair(n)

    def both(levels, hard):  # each solver's answer, or the exception it raised
        answers = []
        for solver in (kept, built):
            try:
                answers.append(solver.solve(levels, hard))
            except Exception as exc:  # noqa: BLE001 (compared below: the same one)
                answers.append((type(exc), str(exc)))
        return answers

    out = [(*both(good, limits), "good")]
    for label, levels, hard in (
            ("nan A", [good[0], Level.trusted(bad, *box, "box")], limits),
            ("nan bound", [Level.trusted_equality(A1, np.array([0.0, np.nan]), "ee"), good[1]],
             limits),
            ("crossed hard", good, Level.trusted(np.eye(n), np.ones(n), -np.ones(n), "limits"))):
        out.append((*both(levels, hard), label))
        out.append((*both(good, limits), "good after " + label))
    for got, want, label in out:
        if isinstance(want, tuple):
            assert got == want, label
        else:
            _assert_same(got, want, label)
    assert kept.n_reference == built.n_reference == 3
    wide = Level.equality(rng.normal(size=(2, n + 1)), np.zeros(2), "wide")
    for solver in (kept, built):  # a kept structure's shapes are checked before its tables
        with pytest.raises(ValueError, match="level 'wide': A has 6 columns, solver expects 5"):
            solver.solve([wide, good[1]], limits)


def test_empty_levels_and_hard_rows_of_no_row():
    """Levels and hard rows of no row, no levels at all: each structure kept and solved as the
    per-call tables solve it, twice (the second from its kept tables)."""
    n = 4
    rng = np.random.default_rng(0)
    kept, built = _pair(n)
    empty = Level(np.zeros((0, n)), np.zeros(0), np.zeros(0), "empty")
    hard = Level(rng.normal(size=(n, n)), -np.full(n, 5.0), np.full(n, 5.0), "hard")
    no_rows = Level(np.zeros((0, n)), np.zeros(0), np.zeros(0), "no rows")
    task = Level.equality(rng.normal(size=(2, n)), rng.normal(size=2), "task")
    for levels, h in (([empty], None), ([], hard), ([], None), ([empty, task], hard),
                      ([task, empty], no_rows), ([task], no_rows), ([task], None)):
        for again in range(2):
            label = ([lvl.name for lvl in levels], None if h is None else h.name, again)
            _assert_same(kept.solve(levels, h), built.solve(levels, h), label)


def test_structures_differing_after_their_first_level_alternate():
    """Two structures alike up to their second level (same level count, same first level and
    hard rows) solved in turn: the last call's tables are tried first and the second level's
    shape sends the call to its own tables, the numbers written into the wrong ones before
    that overwritten on their next use."""
    n = 6
    rng = np.random.default_rng(12)
    kept, built = _pair(n)
    hard = Level(rng.normal(size=(n, n)), -np.full(n, 20.0), np.full(n, 20.0), "hard")
    out = []
    for step in range(12):
        top = Level.equality(rng.normal(size=(2, n)), rng.normal(size=2), "top")
        for m in (3, 1):
            b = rng.normal(size=m)
            low = Level(rng.normal(size=(m, n)), b - 0.5, b + 0.5, "low")
            last = Level.equality(rng.normal(size=(1, n)), rng.normal(size=1), "last")
            out.append((kept.solve([top, low, last], hard), built.solve([top, low, last], hard),
                        (step, m)))
    for got, want, label in out:
        _assert_same(got, want, label)
    assert len(kept.compiled._tables) == 2
