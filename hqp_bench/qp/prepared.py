"""A cascade built once and solved again as its numbers change: the fast path of the public
solver API (:meth:`hqp_bench.qp.hqp.HierarchicalQP.prepare`).

:meth:`HierarchicalQP.solve <hqp_bench.qp.hqp.HierarchicalQP.solve>` takes new
:class:`~hqp_bench.qp.problem.Level` objects on every call and copies their rows and bounds into
the compiled core's tables of that structure (kept for the last few structures:
:class:`~hqp_bench.qp.compiled.CascadeTables`). :class:`PreparedProblem` gives user code the
tables themselves, as a controller's loop holds its tick program's: the levels' rows and bounds
are copied once, new numbers are written into the tables, and :meth:`~PreparedProblem.solve` is
one kernel call on them.

Numbers go in two ways:

* :meth:`PreparedProblem.level` gives a level's :class:`LevelView`: ``A``, ``lower``,
  ``upper`` and ``bounds`` (lower and upper as one (2, m) array, so ``bounds[:] = b`` sets an
  equality level's target in one write) are writable numpy views of the kernel's own tables.
  A write into them is the whole update: nothing checks it then. The kernel checks every row
  and bound when it is called, and a solve with a row not finite, a bound NaN, unreachable or
  crossed raises the ``ValueError`` of :class:`~hqp_bench.qp.problem.Level` naming the level.
* :meth:`PreparedProblem.update` does the same writes with the shapes checked (by index,
  name or ``"hard"``; ``target=`` an equality level's both bounds).

The structure (how many levels, how many rows each, the hard rows' count) is fixed; whether a
row is an equality (lower = upper) is decided on every solve, as in
:meth:`HierarchicalQP.solve`. A cascade the kernel cannot settle goes to the reference core, as
through the solver's fallback chain; so does every solve of a solver built with
``core="reference"``.

A kernel-solved cascade answers a :class:`PreparedSolution`: one copy of the tables taken after
the call (the answer, the kernel's counts, the rows and bounds), from which the slacks and the
freedom are worked out when first asked for. So a solution stays what it was when
the numbers are written again and solved again, and costs nothing for what its reader never
looks at.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from hqp_bench.kernels.codes import BAD_ROWS, SOLVED
from hqp_bench.kernels.workspace import ArenaFull, helper_at
from hqp_bench.qp.compiled import PreparedSolution, TableLayout
from hqp_bench.qp.problem import HQPProblem, HQPSolution, Level

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import HierarchicalQP

__all__ = ["LevelView", "PreparedProblem", "PreparedSolution"]

HARD = "hard"  # the name of the hard rows (update(), level())


class LevelView:
    """One level of a :class:`PreparedProblem` as views of the kernel's tables: ``A`` (m, n),
    ``lower``, ``upper`` (m,) and ``bounds`` (2, m: ``bounds[0]`` is ``lower``, ``bounds[1]``
    ``upper``). Write into them (``view.A[:] = J``, ``view.bounds[:] = b``); the views
    themselves cannot be replaced."""

    __slots__ = ("name", "A", "lower", "upper", "bounds")

    def __init__(self, name: str, A: np.ndarray, bounds: np.ndarray) -> None:
        for key, value in (("name", name), ("A", A), ("lower", bounds[0]), ("upper", bounds[1]),
                           ("bounds", bounds)):
            object.__setattr__(self, key, value)

    def __setattr__(self, key, value) -> None:
        raise AttributeError(f"level {self.name!r}: {key} is a view of the prepared tables; "
                             f"write into it ({key}[:] = ...) instead of replacing it")

    @property
    def m(self) -> int:
        """Number of rows."""
        return self.A.shape[0]

    def __repr__(self) -> str:
        return f"LevelView({self.name!r}, m={self.m}, n={self.A.shape[1]})"


class PreparedProblem:
    """The cascade of ``levels`` (highest priority first) under the ``hard`` rows, prepared for
    repeated solves by ``hqp`` (:meth:`HierarchicalQP.prepare
    <hqp_bench.qp.hqp.HierarchicalQP.prepare>`). The levels are copied: changing them later
    changes nothing here; writing into :meth:`level`'s views, or :meth:`update`, does."""

    def __init__(self, hqp: "HierarchicalQP", levels: Sequence[Level],
                 hard: Level | None = None) -> None:
        problem = HQPProblem(levels, hard)
        problem.check_columns(hqp.n)
        self._hqp = hqp
        n = hqp.n
        self.names = tuple(lvl.name for lvl in problem.levels)
        mh = 0 if hard is None else hard.m
        self._core = core = hqp.compiled
        if core is not None:
            # the compiled core's tables of this structure (one buffer: a solution's copy of
            # what it reads is one copy), this problem's own, not those the core keeps
            t = self._tables = core.tables(problem.levels, hard)
            lay = self._layout = t.layout
            self._rows, fb = t.rows, t.fb
            self._cascade, self._entry, self._ws = t.cascade, t.entry, t.ws
            self._status, self._snap = t.status, t.snap
            self._args = t.args
        else:
            self._cascade = self._entry = self._tables = None
            lay = self._layout = TableLayout.of(n, [lvl.m for lvl in problem.levels], mh)
            m, M = lay.m, lay.m + mh
            f = np.zeros(lay.size)
            self._rows = f[lay.rows0:lay.fb0].reshape(M, n)
            fb = f[lay.fb0:].reshape(5, M)
            for a, lvl in zip(lay.spans, problem.levels):
                self._rows[a[0]:a[1]] = lvl.A
                fb[0, a[0]:a[1]], fb[1, a[0]:a[1]] = lvl.lower, lvl.upper
            if hard is not None:
                self._rows[m:], fb[0, m:], fb[1, m:] = hard.A, hard.lower, hard.upper
        spans, m = lay.spans, lay.m
        self._lower, self._upper = fb[0], fb[1]
        self._views: dict = {}
        for key in range(lay.L):
            a, b = spans[key]
            self._views[key] = LevelView(self.names[key] or str(key), self._rows[a:b],
                                         fb[:2, a:b])
        for key, name in enumerate(self.names):
            self._views.setdefault(name, self._views[key])
        if mh:
            self._views[HARD] = LevelView(HARD, self._rows[m:], fb[:2, m:])

    # ------------------------------------------------------------------ numbers in
    def level(self, level: int | str) -> LevelView:
        """The :class:`LevelView` of ``level`` (its index, its name, or ``"hard"``): writable
        views of the kernel's tables, the same object on every call."""
        if type(level) is str or type(level) is int:  # (not a bool: True is no level)
            hit = self._views.get(level)
            if hit is not None:
                return hit
        if level == HARD:
            raise ValueError("this problem has no hard rows to update")
        if isinstance(level, str):
            raise ValueError(f"no level named {level!r}; the levels are {list(self.names)}")
        if isinstance(level, (int, np.integer)) and not isinstance(level, bool):
            if 0 <= int(level) < len(self.names):
                return self._views[int(level)]
            raise ValueError(f"level {int(level)} out of range: the problem has "
                             f"{len(self.names)}")
        raise ValueError(f"level {level!r}: give a level's index or name, or 'hard'")

    def update(self, level: int | str, A=None, lower=None, upper=None, target=None) -> None:
        """New numbers for one level (its index, its name, or ``"hard"``): any of its rows
        ``A`` and bounds ``lower``, ``upper``; ``target`` sets both bounds (an equality level).
        Shapes are those the level was prepared with (else ``ValueError``); the values are
        checked by the next :meth:`solve`."""
        view = self.level(level)
        if target is not None and (lower is not None or upper is not None):
            raise ValueError("update: give target, or lower/upper, not both")
        if A is not None:
            _write(view, "A", A, view.A, view.A.shape)
        if target is not None:
            _write(view, "target", target, view.bounds, view.lower.shape)
        else:
            if lower is not None:
                _write(view, "lower", lower, view.lower, view.lower.shape)
            if upper is not None:
                _write(view, "upper", upper, view.upper, view.upper.shape)

    # ------------------------------------------------------------------ solving
    def levels(self) -> tuple[list[Level], Level | None]:
        """The levels and hard rows as they are now (validated :class:`Level` copies)."""
        levels = [Level(self._rows[a:b].copy(), self._lower[a:b].copy(),
                        self._upper[a:b].copy(), name)
                  for (a, b), name in zip(self._layout.spans, self.names)]
        m, mh = self._layout.m, self._layout.mh
        hard = None if not mh else Level(self._rows[m:].copy(), self._lower[m:].copy(),
                                         self._upper[m:].copy(), HARD)
        return levels, hard

    def solve(self, slot: str = "") -> HQPSolution:
        """The cascade with the numbers as they are now: one kernel call (a
        :class:`PreparedSolution`), or the reference core (a cascade the kernel does not
        settle, a solver without the compiled core). Bad numbers (a row not finite, a bound
        NaN, unreachable or crossed) raise the ``ValueError`` of :class:`Level` naming the
        level."""
        entry = self._entry
        if entry is not None:
            ws = self._ws
            try:
                entry(*self._args, ws.scratch, ws.iscratch, helper_at)
            except ArenaFull:  # the arenas grow and the call is repeated (Workspace.call)
                ws.call(entry, *self._args)
            status = self._status.item()
            if status == SOLVED:
                return PreparedSolution(self._snap.copy(), self._layout)
            if status != BAD_ROWS:
                self._hqp.chain.handed_over += 1
        levels, hard = self.levels()  # (raises on bad numbers, naming the level)
        return self._hqp.reference.solve(HQPProblem(levels, hard), slot)


def _write(view: LevelView, what: str, value, out: np.ndarray, shape: tuple) -> None:
    """``value`` into ``out`` (a view of the tables) if its shape is ``shape``."""
    if type(value) is not np.ndarray:
        value = np.asarray(value, dtype=float)
    if value.shape != shape:
        raise ValueError(f"level {view.name!r}: {what} has shape {value.shape}, the prepared "
                         f"level has {shape}")
    out[...] = value  # (target: one row into both bounds)
