"""What a kernel call reads and writes besides its tables: the :class:`Workspace` (snapshot
buffers and the two scratch arenas that hold every temporary of a call, so that a call
allocates nothing), the one-cascade program a :class:`Cascade` is, and the hard-row blocks.

A kernel call's temporaries are carved from the scratch arenas (sized by
:func:`scratch_size`; when the kernel raises :class:`ArenaFull` the arenas grow and the call is
repeated, :meth:`Workspace.call`). Plain numpy: the kernel module is passed in.
"""

from __future__ import annotations

import numpy as np

from hqp_bench.kernels.codes import PRM_HEADER, meta_row


class ArenaFull(Exception):
    """Raised by the kernel when a call needs more scratch than its :class:`Workspace`
    holds (before anything is written out of bounds); the workspace grows and the call is
    repeated (:meth:`Workspace.call`). Never seen by a caller of the solver."""


#: this process's addresses of the helpers ``run_program`` calls by address
#: (``arena.CALLED_AT``, in its order), filled in place by
#: :func:`hqp_bench.kernels.build.load`; :meth:`Workspace.call` passes it to every call
helper_at = np.zeros(4, dtype=np.int64)

# run_program's τ_max of a call without torque limits, and its dynamics arguments (M, h, τ_max,
# q̈/τ out) of a call that has none: the hard rows come as written, no τ is formed
NO_LIMITS = np.zeros(0)
NO_DYNAMICS = (np.zeros((0, 0)), np.zeros(0), NO_LIMITS, np.zeros((2, 0)))


def hard_rows(A: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's hard rows: ``A`` (contiguous) and its bounds as one (2, m) array."""
    return np.ascontiguousarray(A, dtype=np.float64), np.array([lower, upper], dtype=np.float64)


def scratch_size(n: int, rows: int, cascades: int) -> tuple[int, int]:
    """Floats and ints of kernel scratch that a tick of ``n`` variables, at most ``rows`` rows
    in a cascade (its levels' and the hard ones: a bound on a level's rows and on the rows it
    inherits) and ``cascades`` cascades needs. The largest user is the level QP's KKT system
    of at most ``N = n + 3 rows`` unknowns (y, a slack per own row, a multiplier per own and
    per inherited row), held with its LU copy and, when singular, the SVD of least squares;
    the kernel checks every carve against the arena's end, so a bound too small costs one
    repeated call (:meth:`Workspace.call`), never a wrong write."""
    N = n + 3 * rows
    return 6 * N * N + 24 * N + 8 * n * n + 256, 8 * N + 4 * cascades + 64


class Workspace:
    """Preallocated buffers of the cascades of one tick: the snapshot buffers (grown, keeping
    their contents, when a tick needs more cascades, levels or inherited rows than seen
    before) and the kernel's two scratch arenas, which hold every temporary of a kernel call
    so that a call allocates nothing:

    * ``scratch`` (float64, 1-D): matrices and vectors of the call, carved stack-wise;
    * ``iscratch`` (int64, 1-D): indices, pivots and 0/1 flags likewise.

    Their size comes from the problem's dimensions (:func:`scratch_size`); a call that needs
    more raises :class:`ArenaFull` inside the kernel, and :meth:`call` doubles the arenas and
    repeats it (``grown`` counts those)."""

    def __init__(self, n: int, cascades: int = 4, levels: int = 8, rows: int = 64) -> None:
        self.n = n
        self.K = self.L = self.R = 0
        self.info = np.zeros(3, dtype=np.int64)
        self.scratch = np.zeros(0)
        self.iscratch = np.zeros(0, dtype=np.int64)
        self.grown = 0
        self._alloc(cascades, levels, rows)

    def _size_scratch(self) -> None:
        nf, ni = scratch_size(self.n, self.R, self.K)
        if nf > self.scratch.shape[0]:
            self.scratch = np.zeros(nf)
        if ni > self.iscratch.shape[0]:
            self.iscratch = np.zeros(ni, dtype=np.int64)

    def call(self, entry, *args) -> None:
        """``entry(*args, scratch, iscratch, addresses)`` (the kernel's ``run_program``;
        the addresses of the helpers it calls, :func:`hqp_bench.kernels.build.load` fills them), repeated with
        doubled arenas while the kernel says they are too small."""
        while True:
            try:
                entry(*args, self.scratch, self.iscratch, helper_at)
                return
            except ArenaFull:  # (which arena ran out is not said: both grow)
                self.scratch = np.zeros(max(2 * self.scratch.shape[0], 1024))
                self.iscratch = np.zeros(max(2 * self.iscratch.shape[0], 256), dtype=np.int64)
                self.grown += 1

    def _alloc(self, K: int, L: int, R: int) -> None:
        n = self.n
        sX = np.zeros((2, K, L + 1, n))
        sZ = np.zeros((K, L + 1, n, n))
        sI = np.zeros((2, K, L + 1), dtype=np.int64)
        sC = np.zeros((K, R, n))
        sCb = np.zeros((2, K, R))
        if self.K:
            k, l, r = self.K, self.L, self.R
            sX[:, :k, :l + 1] = self.sX
            sZ[:k, :l + 1] = self.sZ
            sI[:, :k, :l + 1] = self.sI
            sC[:k, :r] = self.sC
            sCb[:, :k, :r] = self.sCb
        self.sX, self.sZ, self.sI, self.sC, self.sCb = sX, sZ, sI, sC, sCb
        self.K, self.L, self.R = K, L, R
        self._size_scratch()

    def ensure(self, cascades: int, levels: int, rows: int) -> None:
        """Room for this many cascades, levels per cascade and inherited rows per cascade."""
        if cascades > self.K or levels > self.L or rows > self.R:
            self._alloc(max(cascades, self.K), max(levels, self.L), max(rows, self.R))

    def run(self, K, c: "Cascade", prm: np.ndarray) -> np.ndarray:
        """One kernel call for cascade ``c``, a one-cascade program of ``run_program`` from its
        hard rows, with the header ``prm[:PRM_HEADER]`` (tolerances, damping); returns
        (status, level, level solves)."""
        L, R = c.L, c.rows.shape[0]  # inherited rows: at most its own and the hard ones
        if L > self.L or R > self.R:
            self._alloc(self.K, max(L, self.L), max(R, self.R, 2 * self.R if R > self.R else 0))
        c.prm[:PRM_HEADER] = prm[:PRM_HEADER]
        rmap, pref, refmap, roots = _one_cascade_tables(c.M)
        self.call(K.run_program, c.rows, c.fb, c.lvl, rmap, c.refs_x, c.xs, c.meta, pref, refmap,
                  roots, self.sX, self.sZ, self.sI, self.sC, self.sCb, c.prm, c.out,
                  *NO_DYNAMICS[:3], c.tq)
        info = self.info
        out = c.out
        info[0] = out[0]
        info[1] = out[2]
        info[2] = out[3]
        return info


_EMPTY_HARD: dict[int, tuple[np.ndarray, np.ndarray]] = {}
_LAYOUTS: dict[tuple, np.ndarray] = {}
_ONE_CASCADE: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}


def _one_cascade_tables(M: int) -> tuple[np.ndarray, ...]:
    """The tables ``run_program`` reads for one cascade of ``M`` rows and no offsets: every row
    its own source with its own β (``prm[PRM_HEADER + i]``, 1). Shared and never written (the
    kernel only reads them)."""
    hit = _ONE_CASCADE.get(M)
    if hit is None:
        if len(_ONE_CASCADE) >= 4096:
            _ONE_CASCADE.clear()
        rmap = np.empty((M, 2), dtype=np.int64)
        rmap[:, 0] = np.arange(M)
        rmap[:, 1] = PRM_HEADER + np.arange(M)
        hit = _ONE_CASCADE[M] = (rmap, np.zeros((1, 1), dtype=np.int64),
                                 np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))
        for a in hit:
            a.flags.writeable = False
    return hit


def _layout(sizes: tuple[int, ...]) -> np.ndarray:
    """A fresh ``level_table`` (see ``run_program``) for levels of these row counts: copied
    from a template built once per structure (a stack of row starts, no offsets)."""
    key = sizes
    lvl = _LAYOUTS.get(key)
    if lvl is None:
        if len(_LAYOUTS) >= 4096:
            _LAYOUTS.clear()
        L = len(sizes)
        lvl = np.zeros((4, L + 1), dtype=np.int64)
        if L:
            np.cumsum(sizes, out=lvl[0, 1:])
        lvl[1] = -1
        _LAYOUTS[key] = lvl
    return lvl.copy()


class Cascade:
    """One cascade as the one-cascade program ``run_program`` reads (see
    :meth:`Workspace.run`): ``rows`` its levels' rows stacked, then the hard rows; ``fb`` their
    lower and upper bounds, the rows' β (all 1) and (written) the bounds used; ``prm`` the
    header (tolerances, damping) and each row's β; ``x`` the answer."""

    __slots__ = ("rows", "fb", "lvl", "refs_x", "meta", "prm", "xs", "out", "L", "M", "x", "tq")

    def __init__(self, levels, hard: tuple[np.ndarray, np.ndarray], n: int) -> None:
        HA, hb = hard
        sizes = tuple([lvl.A.shape[0] for lvl in levels])
        M, mh, L = sum(sizes), HA.shape[0], len(sizes)
        rows = np.empty((M + mh, n))
        fb = np.empty((5, M + mh))
        if L:
            np.concatenate([lvl.A for lvl in levels], out=rows[:M])
            np.concatenate([lvl.lower for lvl in levels], out=fb[0, :M])
            np.concatenate([lvl.upper for lvl in levels], out=fb[1, :M])
        rows[M:] = HA
        fb[:2, M:] = hb
        prm = np.empty(PRM_HEADER + M)
        prm[PRM_HEADER:] = 1.0
        self.lvl = _layout(sizes)
        self.meta = np.array([meta_row(first_row=0, rows=M, first_level=0, levels=L, first_ref=0,
                                       refs=0, first_rmap=0, hard_rows=mh, hard_start=M, slot=0,
                                       start_slot=-1)], dtype=np.int64)
        self.rows, self.fb, self.prm, self.L, self.M = rows, fb, prm, L, M
        self.refs_x = np.zeros((0, n + 1))
        self.xs = np.empty((1, n))
        self.x = self.xs[0]
        self.out = np.zeros(7, dtype=np.int64)
        self.tq = np.zeros((3, 2))  # [2, 1]: the share of a step its damping withheld (last call)

    # views, for reading results (not on the per-tick path)
    @property
    def starts(self) -> np.ndarray:
        return self.lvl[0]

    @property
    def freedom(self) -> np.ndarray:
        return self.lvl[2, :self.L]

    @property
    def nqp(self) -> np.ndarray:
        return self.lvl[3, :self.L]

    @property
    def lo_b(self) -> np.ndarray:
        return self.fb[3, :self.M]

    @property
    def hi_b(self) -> np.ndarray:
        return self.fb[4, :self.M]


def stack(levels, hard: tuple[np.ndarray, np.ndarray], n: int) -> Cascade:
    """The kernel's view of ``levels`` (and the ``hard`` block of :func:`hard_rows`): rows
    stacked, a plain cascade (every β 1, no offsets) in snapshot slot 0."""
    return Cascade(levels, hard, n)


def no_hard_rows(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The empty hard rows for ``n`` variables (shared, never written)."""
    h = _EMPTY_HARD.get(n)
    if h is None:
        h = _EMPTY_HARD[n] = (np.zeros((0, n)), np.zeros((2, 0)))
    return h
