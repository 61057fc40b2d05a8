"""The compiled core: the cascade of one :class:`~hqp_bench.qp.problem.HQPProblem` in one
call of the numba kernel (:mod:`hqp_bench.kernels`: a one-cascade program of ``run_program``),
declining (None) a cascade with a level the kernel cannot settle; and the kernel's header
(tolerances, damping) that the tick programs of :mod:`hqp_bench.transition.program` share.

The kernel's tables of a one-cascade program depend on the problem's structure only: the
number of columns (the core's ``n``), the row count of each level and of the hard rows. Whether
a row is an equality or an inequality, the bounds, the damping (``Λ²``, band: header slots
written per call) are numbers the kernel reads on every call. :class:`CascadeTables` holds one
structure's tables in one buffer with the kernel's arguments bound; the core keeps the tables
of the last few structures it solved (:attr:`CompiledCore.keep`), so that a solve of a
structure seen before copies the levels' numbers into them and calls the kernel, and answers a
:class:`PreparedSolution` (the slacks worked out when first read, from a copy of the tables).
:meth:`HierarchicalQP.prepare <hqp_bench.qp.hqp.HierarchicalQP.prepare>` builds on the same
tables.

Loading the kernel raises :class:`~hqp_bench.kernels.build.CoreUnavailable` with the cause
when numba is missing or the kernel does not build.
"""

from __future__ import annotations

import numpy as np

from hqp_bench.kernels.build import compiled_overload, load as load_kernel
from hqp_bench.kernels.codes import (PRM_BAND, PRM_BLEND_DAMPING, PRM_DAMPING, PRM_FEAS_TOL,
                                     PRM_HEADER, PRM_RANK_TOL, PRM_RELAX_TOL, SOLVED)
from hqp_bench.kernels.workspace import (NO_DYNAMICS, ArenaFull, Cascade, Workspace,
                                         _one_cascade_tables, hard_rows, helper_at,
                                         no_hard_rows, stack)
from hqp_bench.qp.cores import SolverSettings
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level

__all__ = ["CascadeTables", "CompiledCore", "PreparedSolution", "TableLayout", "kernel_header"]

_TQ = 6  # floats of the kernel's tq table (3, 2)
_OUT = 7  # ints of its out array for one cascade (6 + cascades)
# numpy's flags C_CONTIGUOUS | ALIGNED: a level whose A has both gets its slacks from the tables'
# copy of its rows bit for bit as from its own A (3,600 random levels, at any offset in a
# buffer); a Fortran-ordered or strided A takes another matmul path (985 of 2,400 slacks
# differed in their last bits), so such a level's slacks are computed from it at once
_C_ALIGNED = 0x1 | 0x100


def _plain(A: np.ndarray) -> bool:
    """Whether ``A @ x`` is the product the tables' copy of ``A`` gives (see _C_ALIGNED)."""
    return A.flags.num & _C_ALIGNED == _C_ALIGNED


def kernel_header(settings: SolverSettings, damping: TransitionDamping = NO_DAMPING,
                  out: np.ndarray | None = None, blend_damping: float = 0.0,
                  band: float | None = None) -> np.ndarray:
    """The first ``PRM_HEADER`` slots of the kernel's ``prm``: the tolerances of
    ``settings``, the reference cascades' ``damping`` (its ``band`` unless ``band`` is given)
    and the ``Λ²`` of the cascades of weight 1 (``blend_damping``); into ``out`` if given."""
    prm = np.empty(PRM_HEADER) if out is None else out
    prm[PRM_RANK_TOL] = settings.rank_tol
    prm[PRM_FEAS_TOL] = settings.feas_tol
    prm[PRM_RELAX_TOL] = settings.relax_tol
    prm[PRM_DAMPING] = damping.lambda_max * damping.lambda_max
    prm[PRM_BAND] = damping.band if band is None else band
    prm[PRM_BLEND_DAMPING] = blend_damping
    return prm


class TableLayout:
    """Where a one-cascade program's numbers are in its tables, one float64 buffer: ``x`` (n),
    the kernel's ``tq`` (3, 2), its ``out`` (7) and level table (4, L + 1) as int64 views of
    the same bytes, the rows (m + mh, n), the bounds table (5, m + mh: lower, upper, then the
    kernel's own). ``spans`` are the levels' rows (start, end). The first :attr:`snap` floats
    are all a solution reads, so that its copy of them is one copy (a copy of the ints apart
    cost 0.26 µs more a solve, measured)."""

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

    @classmethod
    def of(cls, n: int, sizes, mh: int) -> "TableLayout":
        """The layout of levels of these row counts under ``mh`` hard rows."""
        ends = np.cumsum(sizes, dtype=int).tolist()
        return cls(n, list(zip([0] + ends[:-1], ends)), mh)


class PreparedSolution(HQPSolution):
    """An :class:`~hqp_bench.qp.problem.HQPSolution` of a kernel-solved cascade (status
    SOLVED), read from its own copy of the tables taken after the kernel call: ``x`` (the
    kernel's answer, a copy of its own), ``n_qp``, ``freedom``, ``withheld`` and the
    ``slacks`` (``lower <= A x + w <= upper``, as :meth:`Level.slack
    <hqp_bench.qp.problem.Level.slack>`), the slacks worked out when first read."""

    __slots__ = ("x", "_f", "_layout", "_slacks")
    status = HQPStatus.SOLVED

    def __init__(self, f: np.ndarray, layout: TableLayout) -> None:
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


class CascadeTables:
    """The kernel's one-cascade program for one structure (the row counts of the levels and
    of the hard rows, ``n`` columns), built from ``levels`` and the ``hard`` block of
    :func:`~hqp_bench.kernels.workspace.hard_rows`, in one float64 buffer ``f``
    (:class:`TableLayout`): ``rows`` (m + mh, n) and ``fb`` (5, m + mh: the bounds, then the
    kernel's own) are views of it, the kernel's arguments are bound once (:meth:`bind`) and
    its header is that of an undamped cascade of weight 1 until :meth:`run` writes the
    damping; ``entry`` is ``run_program``'s compiled overload for those arguments' types
    (they are the same arrays on every call; the arenas, when they grow, arrays of the same
    types). New numbers of the same structure are copied in (:meth:`load`); nothing else of
    the tables is reset, as in the controller's tick programs: a one-cascade call starts from
    its hard rows and writes every table it reads before reading it."""

    __slots__ = ("layout", "f", "rows", "fb", "cascade", "args", "status", "snap", "prm",
                 "entry", "ws", "_dest", "_hard_dest", "_hard_shape", "_header", "_call")

    def __init__(self, core: "CompiledCore", levels, hard: tuple[np.ndarray, np.ndarray],
                 hard_shape: tuple | None = None) -> None:
        n = core.n
        mh = hard[0].shape[0]
        lay = self.layout = TableLayout.of(n, [lvl.A.shape[0] for lvl in levels], mh)
        M = lay.m + mh
        f = self.f = np.zeros(lay.size)
        self.rows = f[lay.rows0:lay.fb0].reshape(M, n)
        self.fb = f[lay.fb0:].reshape(5, M)
        c = self.cascade = stack(levels, hard, n)
        if (c.out.shape, c.lvl.shape, c.tq.shape) != ((_OUT,), (4, lay.L + 1), (3, 2)):
            raise RuntimeError(f"the kernel's cascade tables changed shape (out {c.out.shape}, "
                               f"level table {c.lvl.shape}, tq {c.tq.shape}): TableLayout "
                               f"must follow them")
        self.rows[:] = c.rows
        self.fb[:] = c.fb
        c.rows, c.fb, c.xs, c.tq = self.rows, self.fb, f[:n].reshape(1, n), \
            f[n:n + _TQ].reshape(3, 2)
        c.x = c.xs[0]
        ints = f[lay.out0:lay.rows0].view(np.int64)  # (the same bytes: see TableLayout)
        ints[_OUT:] = c.lvl.ravel()
        c.out, c.lvl = ints[:_OUT], ints[_OUT:].reshape(4, lay.L + 1)
        self.status = ints[:1]
        self.snap = f[:lay.snap]
        self.prm = c.prm
        # each level's rows and bounds in the tables, and the hard rows' (load: a write into
        # a view made once costs 0.2 µs, where a concatenation of the levels took 1.8 a table)
        fb = self.fb
        self._dest = [(self.rows[a:b], fb[0, a:b], fb[1, a:b]) for a, b in lay.spans]
        m = lay.m
        self._hard_dest = (self.rows[m:], fb[0, m:], fb[1, m:])
        self._hard_shape = hard_shape
        # the header of an undamped cascade of weight 1; the core's settings are a frozen
        # dataclass, so only the damping slots change later (run)
        kernel_header(core.settings, NO_DAMPING, c.prm[:PRM_HEADER], 0.0, 0.0)
        self.ws = core.workspace
        self.bind()
        self.entry = compiled_overload(core.kernel.run_program,
                                       (*self.args, self.ws.scratch, self.ws.iscratch, helper_at))
        self._header = (0.0, 0.0)  # (Λ², band) in the header
        self._call = ()  # the arguments with the arenas they were last called with

    def bind(self) -> None:
        """The kernel's arguments, bound once: the tables and the workspace's snapshot
        buffers, grown for this cascade if need be (as :meth:`Workspace.run
        <hqp_bench.kernels.workspace.Workspace.run>` grows them). A later call through the
        same workspace may replace its buffers by larger ones; those bound here stay these
        tables', large enough for them (a call starts from the hard rows, reading no snapshot
        an earlier call left), so nothing is checked per call."""
        ws, c = self.ws, self.cascade
        L, R = c.L, c.rows.shape[0]
        if L > ws.L or R > ws.R:
            ws.ensure(ws.K, max(L, ws.L), max(R, ws.R, 2 * ws.R if R > ws.R else 0))
        rmap, pref, refmap, roots = _one_cascade_tables(c.M)
        self.args = (c.rows, c.fb, c.lvl, rmap, c.refs_x, c.xs, c.meta, pref, refmap, roots,
                     ws.sX, ws.sZ, ws.sI, ws.sC, ws.sCb, c.prm, c.out, *NO_DYNAMICS[:3], c.tq)

    def load(self, levels, hard: Level | None) -> bool | None:
        """The numbers of ``levels`` and ``hard`` into the rows and bounds (the same values
        :func:`~hqp_bench.kernels.workspace.stack` writes) if they have these tables' shapes
        (checked as they go in: the core tries its last call's tables so, without a key),
        else None, the numbers then partly written (the next load writes all of them). True
        when every level's ``A`` is C-contiguous and aligned (its slacks may then come from
        the tables: ``_C_ALIGNED``)."""
        dest = self._dest
        if len(levels) != len(dest):
            return None
        hs = self._hard_shape
        if hard is None:
            if hs is not None:
                return None
        elif hard.A.shape != hs:
            return None
        plain = True
        for (A, lo, hi), lvl in zip(dest, levels):
            a = lvl.A
            if a.shape != A.shape:
                return None
            A[...] = a
            if a.flags.num & _C_ALIGNED != _C_ALIGNED:
                plain = False
            lo[...] = lvl.lower
            hi[...] = lvl.upper
        if hard is not None:
            A, lo, hi = self._hard_dest
            A[...] = hard.A
            lo[...] = hard.lower
            hi[...] = hard.upper
        return plain

    def run(self, blend_damping: float = 0.0, band: float = 0.0) -> int:
        """One kernel call on the numbers as they are (the damping ``Λ² = blend_damping`` in
        ``band``); returns its status."""
        if self._header != (blend_damping, band):
            prm = self.prm
            prm[PRM_BLEND_DAMPING] = blend_damping
            prm[PRM_BAND] = band
            self._header = (blend_damping, band)
        ws = self.ws
        call = self._call
        if not call or call[-3] is not ws.scratch or call[-2] is not ws.iscratch:
            call = self._call = (*self.args, ws.scratch, ws.iscratch, helper_at)
        try:
            self.entry(*call)
        except ArenaFull:  # the arenas grow and the call is repeated (Workspace.call)
            ws.call(self.entry, *self.args)
        return self.status.item()

    def solution(self, levels=None) -> HQPSolution:
        """The answer of the last call (status SOLVED): a :class:`PreparedSolution` with a copy
        of the tables of its own, or, given the ``levels`` solved, an :class:`HQPSolution`
        with their slacks worked out now (``Level.slack``)."""
        if levels is None:
            return PreparedSolution(self.snap.copy(), self.layout)
        c = self.cascade
        x = c.x.copy()
        return HQPSolution(x=x, slacks=[lvl.slack(x) for lvl in levels], n_qp=int(c.out[3]),
                           status=HQPStatus.SOLVED, freedom=c.freedom.tolist(),
                           withheld=float(c.tq[2, 1]))


class CompiledCore:
    """The numba kernel as a :class:`~hqp_bench.qp.cores.Core`: ``kernel`` (the loaded module),
    ``workspace`` (its snapshot buffers and scratch arenas, shared with the tick programs run
    through the same solver). ``keep``: how many structures' :class:`CascadeTables` it keeps
    (the oldest made goes first; 0: the tables are built for every call, and the solution's
    slacks are worked out at once)."""

    name = "compiled"
    KEEP = 8  # structures kept, each with its tables (about (m + mh) (n + 5) floats)

    def __init__(self, n: int, settings: SolverSettings = SolverSettings(),
                 keep: int = KEEP) -> None:
        self.n = int(n)
        self.settings = settings
        self.kernel = load_kernel()
        self.workspace = Workspace(self.n)
        self._prm = np.zeros(PRM_HEADER)
        self.keep = int(keep)
        self._tables: dict[tuple, CascadeTables] = {}
        self._last: CascadeTables | None = None  # the tables of the last call

    def solve(self, problem: HQPProblem, slot: str = "") -> HQPSolution | None:
        """The cascade in one kernel call; None when the kernel does not settle it (the next
        core solves it, with the QP backend for the level in question). Its damping: that of
        a cascade of weight 1 (``Λ²`` = ``problem.damping``)."""
        return self.solve_levels(problem.levels, problem.hard, problem.damping, problem.band)

    def solve_levels(self, levels: tuple, hard: Level | None = None, damping: float = 0.0,
                     band: float = 0.0) -> HQPSolution | None:
        """:meth:`solve` of the problem of ``levels`` (a tuple), ``hard``, ``damping`` (Λ²) and
        ``band``, without the :class:`~hqp_bench.qp.problem.HQPProblem` around them."""
        if self.keep <= 0:
            HQPProblem(levels, hard).check_columns(self.n)
            c = stack(levels, self.hard_block(hard), self.n)
            info = self.run(c, blend_damping=damping, band=band)
            if info[0] != SOLVED:
                return None
            x = c.x.copy()
            return HQPSolution(x=x, slacks=[lvl.slack(x) for lvl in levels], n_qp=int(info[2]),
                               status=HQPStatus.SOLVED, freedom=c.freedom.tolist(),
                               withheld=float(c.tq[2, 1]))
        # the structure: the shapes (a hit has the columns checked when its tables were made);
        # the last call's tables first, their shapes checked as the numbers go in
        t = self._last
        plain = None if t is None else t.load(levels, hard)
        if plain is None:
            key = (tuple([lvl.A.shape for lvl in levels]), None if hard is None else hard.A.shape)
            t = self._tables.get(key)
            if t is None:
                HQPProblem(levels, hard).check_columns(self.n)
                t = self.tables(levels, hard, key)
                plain = all([_plain(lvl.A) for lvl in levels])
            else:
                plain = t.load(levels, hard)
            self._last = t
        if t.run(damping, band) != SOLVED:
            return None
        return t.solution() if plain else t.solution(levels)

    def tables(self, levels, hard: Level | None, key: tuple | None = None) -> CascadeTables:
        """New :class:`CascadeTables` of ``levels`` under ``hard`` (kept under ``key`` if
        given, the oldest kept going when ``keep`` are)."""
        t = CascadeTables(self, levels, self.hard_block(hard),
                          None if hard is None else hard.A.shape)
        if key is not None:
            kept = self._tables
            if len(kept) >= self.keep:
                del kept[next(iter(kept))]
            kept[key] = t
        return t

    def run(self, c: Cascade, blend_damping: float = 0.0, band: float | None = None) -> np.ndarray:
        """One kernel call on the stacked cascade ``c`` (a cascade of weight 1, from its hard
        rows; damped by ``Λ² = blend_damping``); returns its info array (status, level, level
        solves)."""
        prm = kernel_header(self.settings, NO_DAMPING, self._prm, blend_damping, band)
        return self.workspace.run(self.kernel, c, prm)

    def hard_block(self, hard: Level | None) -> tuple[np.ndarray, np.ndarray]:
        """The hard rows as the kernel reads them (``[A | lower | upper]``)."""
        if hard is None:
            return no_hard_rows(self.n)
        return hard_rows(hard.A, hard.lower, hard.upper)
