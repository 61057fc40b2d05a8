"""A cascade built once and solved again as its numbers change: the fast path of the public
solver API (:meth:`hqp_bench.qp.hqp.HierarchicalQP.prepare`).

:meth:`HierarchicalQP.solve <hqp_bench.qp.hqp.HierarchicalQP.solve>` builds the compiled
core's tables for every call (rows stacked, bounds, level table, the solution's slacks level by
level). A controller's loop does that once per stack structure and then only writes numbers.
:class:`PreparedProblem` gives user code the same: the levels' rows and bounds are copied once
into the tables, :meth:`~PreparedProblem.update` writes new numbers in place and
:meth:`~PreparedProblem.solve` is one kernel call. The structure (how many levels, how many
rows each, the hard rows' count) is fixed; whether a row is an equality (lower = upper) is
decided on every solve, as in :meth:`HierarchicalQP.solve`. A cascade the kernel cannot settle
goes to the reference core, as through the solver's fallback chain; so does every solve of a
solver built with ``core="reference"``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from hqp_bench.kernels.codes import BAD_ROWS, SOLVED
from hqp_bench.kernels.workspace import stack
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import HierarchicalQP

__all__ = ["PreparedProblem"]

HARD = "hard"  # update()'s name of the hard rows


class PreparedProblem:
    """The cascade of ``levels`` (highest priority first) under the ``hard`` rows, prepared for
    repeated solves by ``hqp`` (:meth:`HierarchicalQP.prepare
    <hqp_bench.qp.hqp.HierarchicalQP.prepare>`). The levels are copied: changing them later
    changes nothing here; :meth:`update` does."""

    def __init__(self, hqp: "HierarchicalQP", levels: Sequence[Level],
                 hard: Level | None = None) -> None:
        problem = HQPProblem(levels, hard)
        problem.check_columns(hqp.n)
        self._hqp = hqp
        self.names = tuple(lvl.name for lvl in problem.levels)
        sizes = [lvl.m for lvl in problem.levels]
        ends = np.cumsum(sizes, dtype=int).tolist()
        self._spans = list(zip([0] + ends[:-1], ends))  # each level's rows (start, end)
        m = ends[-1] if ends else 0
        mh = 0 if hard is None else hard.m
        self._m, self._mh = m, mh
        self._level_views: dict = {}
        self._core = hqp.compiled
        if self._core is not None:
            self._cascade = stack(problem.levels, self._core.hard_block(hard), hqp.n)
            self._rows = self._cascade.rows
            self._lower, self._upper = self._cascade.fb[0], self._cascade.fb[1]
        else:
            self._cascade = None
            self._rows = np.empty((m + mh, hqp.n))
            self._lower, self._upper = np.empty(m + mh), np.empty(m + mh)
            for i, lvl in enumerate(problem.levels):
                self._write(i, lvl.A, lvl.lower, lvl.upper)
            if hard is not None:
                self._write(HARD, hard.A, hard.lower, hard.upper)
        self._ax = np.empty(m)
        self._freedom = None if self._cascade is None else self._cascade.freedom

    # ------------------------------------------------------------------ numbers in
    def _views(self, level: int | str) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
        """(name, A, lower, upper) of ``level`` (its index, its name, or ``"hard"``): views of
        the tables, made once per level."""
        hit = self._level_views.get(level)
        if hit is not None:
            return hit
        if level == HARD:
            if not self._mh:
                raise ValueError("this problem has no hard rows to update")
            r0, r1, name = self._m, self._m + self._mh, HARD
        else:
            if isinstance(level, str):
                if level not in self.names:
                    raise ValueError(f"no level named {level!r}; the levels are "
                                     f"{list(self.names)}")
                index = self.names.index(level)
            elif isinstance(level, (int, np.integer)) and not isinstance(level, bool):
                index = int(level)
            else:
                raise ValueError(f"level {level!r}: give a level's index or name, or 'hard'")
            if not 0 <= index < len(self.names):
                raise ValueError(f"level {index} out of range: the problem has "
                                 f"{len(self.names)}")
            r0, r1 = self._spans[index]
            name = self.names[index] or str(index)
        hit = (name, self._rows[r0:r1], self._lower[r0:r1], self._upper[r0:r1])
        self._level_views[level] = hit
        return hit

    def _write(self, level: int | str, A, lower, upper) -> None:
        name, *views = self._views(level)
        for what, value, out in (("A", A, views[0]), ("lower", lower, views[1]),
                                 ("upper", upper, views[2])):
            if value is None:
                continue
            if type(value) is not np.ndarray:
                value = np.asarray(value, dtype=float)
            if value.shape != out.shape:
                raise ValueError(f"level {name!r}: {what} has shape {value.shape}, the prepared "
                                 f"level has {out.shape}")
            np.copyto(out, value)

    def update(self, level: int | str, A=None, lower=None, upper=None, target=None) -> None:
        """New numbers for one level (its index, its name, or ``"hard"``): any of its rows
        ``A`` and bounds ``lower``, ``upper``; ``target`` sets both bounds (an equality level).
        Shapes are those the level was prepared with (else ``ValueError``); the values are
        checked by the next :meth:`solve`."""
        if target is not None:
            if lower is not None or upper is not None:
                raise ValueError("update: give target, or lower/upper, not both")
            lower = upper = target
        self._write(level, A, lower, upper)

    # ------------------------------------------------------------------ solving
    def levels(self) -> tuple[list[Level], Level | None]:
        """The levels and hard rows as they are now (validated :class:`Level` copies)."""
        levels = [Level(self._rows[a:b].copy(), self._lower[a:b].copy(),
                        self._upper[a:b].copy(), name)
                  for (a, b), name in zip(self._spans, self.names)]
        m, mh = self._m, self._mh
        hard = None if not mh else Level(self._rows[m:].copy(), self._lower[m:].copy(),
                                         self._upper[m:].copy(), HARD)
        return levels, hard

    def solve(self, slot: str = "") -> HQPSolution:
        """The cascade with the numbers as they are now: one kernel call, or the reference
        core (a cascade the kernel does not settle, a solver without the compiled core).
        Bad numbers (a row not finite, a bound NaN or crossed) raise the ``ValueError`` of
        :class:`Level` naming the level."""
        core = self._core
        if core is not None:
            c = self._cascade
            status, _, n_qp = core.run(c).tolist()
            if status == SOLVED:
                x = c.x.copy()
                m = self._m
                ax = self._ax
                np.matmul(self._rows[:m], x, out=ax)
                slack = np.empty(m)  # fresh: the solution's slacks are views of it
                np.maximum(ax, self._lower[:m], out=slack)
                np.minimum(slack, self._upper[:m], out=slack)
                np.subtract(slack, ax, out=slack)
                return HQPSolution(x=x, slacks=[slack[a:b] for a, b in self._spans],
                                   n_qp=n_qp, status=HQPStatus.SOLVED,
                                   freedom=self._freedom.tolist(), withheld=float(c.tq[2, 1]))
            if status != BAD_ROWS:
                self._hqp.chain.handed_over += 1
        levels, hard = self.levels()  # (raises on bad numbers, naming the level)
        return self._hqp.reference.solve(HQPProblem(levels, hard), slot)
