"""A cascade built once and solved again as its numbers change: the fast path of the public
solver API (:meth:`hqp_bench.qp.hqp.HierarchicalQP.prepare`).

:meth:`HierarchicalQP.solve <hqp_bench.qp.hqp.HierarchicalQP.solve>` builds the compiled
core's tables for every call (rows stacked, bounds, level table, the solution's slacks level by
level). A controller's loop does that once per stack structure and then only writes numbers.
:class:`PreparedProblem` gives user code the same: the levels' rows and bounds are copied once
into the kernel's tables, and :meth:`~PreparedProblem.solve` is one kernel call on them.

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

from hqp_bench.kernels.codes import BAD_ROWS, PRM_HEADER, SOLVED
from hqp_bench.kernels.workspace import (NO_DYNAMICS, ArenaFull, _one_cascade_tables,
                                         helper_at, stack)
from hqp_bench.qp.compiled import kernel_header
from hqp_bench.qp.damping import NO_DAMPING
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import HierarchicalQP

__all__ = ["LevelView", "PreparedProblem", "PreparedSolution"]

HARD = "hard"  # the name of the hard rows (update(), level())
_TQ = 6  # floats of the kernel's tq table (3, 2)
_OUT = 7  # ints of its out array for one cascade (6 + cascades)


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


class _Layout:
    """Where a prepared problem's numbers are in its tables, one float64 buffer: ``x`` (n), the
    kernel's ``tq`` (3, 2), its ``out`` (7) and level table (4, L + 1) as int64 views of the
    same bytes, the rows (m + mh, n), the bounds table (5, m + mh: lower, upper, then the
    kernel's own). The first :attr:`snap` floats are all a solution reads, so that its copy of
    them is one copy (a copy of the ints apart cost 0.26 µs more a solve, measured)."""

    __slots__ = ("n", "m", "mh", "L", "spans", "out0", "lvl0", "rows0", "fb0", "snap", "size")

    def __init__(self, n: int, spans: list[tuple[int, int]], mh: int) -> None:
        self.n, self.spans, self.mh, self.L = n, spans, mh, len(spans)
        self.m = m = spans[-1][1] if spans else 0
        self.out0 = n + _TQ
        self.lvl0 = self.out0 + _OUT
        self.rows0 = self.lvl0 + 4 * (self.L + 1)
        self.fb0 = self.rows0 + (m + mh) * n
        self.snap = self.fb0 + 2 * (m + mh)
        self.size = self.fb0 + 5 * (m + mh)


class PreparedSolution(HQPSolution):
    """An :class:`~hqp_bench.qp.problem.HQPSolution` of a kernel-solved prepared cascade
    (status SOLVED), read from its own copy of the tables taken after the kernel call: ``x``
    (the kernel's answer, a copy of its own), ``n_qp``, ``freedom``, ``withheld`` and the
    ``slacks`` (``lower <= A x + w <= upper``, as :meth:`Level.slack
    <hqp_bench.qp.problem.Level.slack>`), the slacks worked out when first read."""

    __slots__ = ("x", "_f", "_layout", "_slacks")
    status = HQPStatus.SOLVED

    def __init__(self, f: np.ndarray, layout: _Layout) -> None:
        self._f = f
        self._layout = layout
        self._slacks = None
        self.x = f[:layout.n].copy()  # its own: the slacks are of f's, whatever is done to x

    @property
    def slacks(self) -> list[np.ndarray]:  # type: ignore[override]
        out = self._slacks
        if out is None:
            lay, f = self._layout, self._f
            x = f[:lay.n]
            n, m, mh = lay.n, lay.m, lay.mh
            fb = lay.fb0 - lay.rows0  # the bounds' start, from the rows' start
            t = f[lay.rows0:lay.snap]
            rows = t[:m * n].reshape(m, n)
            ax = np.empty(m)
            for a, b in lay.spans:  # level by level: the products of Level.slack, to the bit
                np.matmul(rows[a:b], x, out=ax[a:b])
            w = np.maximum(ax, t[fb:fb + m])  # (elementwise: the same stacked or not)
            np.minimum(w, t[fb + m + mh:fb + 2 * m + mh], out=w)
            w -= ax
            out = self._slacks = [w[a:b] for a, b in lay.spans]
        return out

    @property
    def freedom(self) -> list[int]:  # type: ignore[override]
        lay = self._layout
        start = lay.lvl0 + 2 * (lay.L + 1)  # the level table's row 2
        return self._f[start:start + lay.L].view(np.int64).tolist()

    @property
    def n_qp(self) -> int:  # type: ignore[override]
        return int(self._f[self._layout.out0 + 3:self._layout.out0 + 4].view(np.int64)[0])

    @property
    def withheld(self) -> float:  # type: ignore[override]
        return float(self._f[self._layout.n + 5])  # tq[2, 1]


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
        ends = np.cumsum([lvl.m for lvl in problem.levels], dtype=int).tolist()
        spans = list(zip([0] + ends[:-1], ends))  # each level's rows (start, end)
        mh = 0 if hard is None else hard.m
        lay = self._layout = _Layout(n, spans, mh)
        m, M = lay.m, lay.m + mh
        # the tables, one buffer (_Layout), so that a solution's copy of what it reads is one
        # copy; the kernel's arrays are C-contiguous views of it
        f = self._f = np.zeros(lay.size)
        self._rows = f[lay.rows0:lay.fb0].reshape(M, n)
        fb = f[lay.fb0:].reshape(5, M)
        self._core = core = hqp.compiled
        if core is not None:
            c = stack(problem.levels, core.hard_block(hard), n)
            if (c.out.shape, c.lvl.shape, c.tq.shape) != ((_OUT,), (4, lay.L + 1), (3, 2)):
                raise RuntimeError(f"the kernel's cascade tables changed shape (out "
                                   f"{c.out.shape}, level table {c.lvl.shape}, tq "
                                   f"{c.tq.shape}): _Layout must follow them")
            self._rows[:] = c.rows
            fb[:] = c.fb
            c.rows, c.fb, c.xs, c.tq = self._rows, fb, f[:n].reshape(1, n), \
                f[n:n + _TQ].reshape(3, 2)
            c.x = c.xs[0]
            ints = f[lay.out0:lay.rows0].view(np.int64)  # (the same bytes: see _Layout)
            ints[_OUT:] = c.lvl.ravel()
            c.out, c.lvl = ints[:_OUT], ints[_OUT:].reshape(4, lay.L + 1)
            self._status = ints[:1]
            self._snap = f[:lay.snap]
            # the header of HierarchicalQP.solve's call (an undamped cascade of weight 1),
            # written once: the core's settings are a frozen dataclass
            kernel_header(core.settings, NO_DAMPING, c.prm[:PRM_HEADER], 0.0, 0.0)
            self._cascade = c
            self._entry = core.kernel.run_program
            self._ws = core.workspace
            self._bind()
        else:
            self._cascade = self._entry = None
            for a, lvl in zip(spans, problem.levels):
                self._rows[a[0]:a[1]] = lvl.A
                fb[0, a[0]:a[1]], fb[1, a[0]:a[1]] = lvl.lower, lvl.upper
            if hard is not None:
                self._rows[m:], fb[0, m:], fb[1, m:] = hard.A, hard.lower, hard.upper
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

    def _bind(self) -> None:
        """The kernel's arguments, bound once: the cascade's tables and the workspace's
        snapshot buffers, grown for this cascade if need be (as :meth:`Workspace.run
        <hqp_bench.kernels.workspace.Workspace.run>` grows them). A later call through the
        same workspace may replace its buffers by larger ones; those bound here stay this
        problem's, large enough for it (a call starts from the hard rows, reading no snapshot
        an earlier call left), so nothing is checked per solve."""
        ws, c = self._ws, self._cascade
        L, R = c.L, c.rows.shape[0]
        if L > ws.L or R > ws.R:
            ws.ensure(ws.K, max(L, ws.L), max(R, ws.R, 2 * ws.R if R > ws.R else 0))
        rmap, pref, refmap, roots = _one_cascade_tables(c.M)
        self._args = (c.rows, c.fb, c.lvl, rmap, c.refs_x, c.xs, c.meta, pref, refmap, roots,
                      ws.sX, ws.sZ, ws.sI, ws.sC, ws.sCb, c.prm, c.out, *NO_DYNAMICS[:3], c.tq)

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
