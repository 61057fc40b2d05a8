"""A tick's cascades as index tables for the compiled core: built once per stack structure.

The cascades a tick solves (the plain stack; during a transition the blended cascade of eqs.
11-17 and the offset cascades its blended levels are pulled towards; the avoidance level and
the singular split on top) change their *structure* only when a transition starts or ends,
when avoidance rows appear or disappear, or when a singular split starts or stops. Between
those moments only numbers change: the rows of the tasks and the activations β.

A :class:`TickProgram` holds that structure as the tables the kernel's ``run_program`` reads:
which rows of the tick's row buffer every level of every cascade takes, which β each row is
blended with, which cascade each blended level is offset by, and how long a prefix any two
cascades have in common (solved once). Each tick the controller writes the tasks' rows into
the program's buffer, writes the β values into ``prm`` and makes **one** kernel call, which
solves every cascade the tick needs from measured rows to q̈.

The tables are made from the cascade specs of :mod:`hqp_bench.transition.specs` themselves, built
once from the structure's :class:`~hqp_bench.transition.betas.BetaSlots`: each blended entry
holds :class:`~hqp_bench.transition.betas.Beta` references (s, 1 - s, avoidance row i,
singular split j), and each reference is one β slot of ``prm`` (:meth:`TickProgram.slot`). The
program therefore solves the cascades :class:`~hqp_bench.transition.solver.CascadeSolver` solves
for the same structure, level for level.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from hqp_bench.kernels.codes import META_COLUMNS, META_FIRST_LEVEL, PRM_HEADER, meta_row
from hqp_bench.kernels.build import compiled_overload
from hqp_bench.kernels.workspace import NO_DYNAMICS, ArenaFull, helper_at
from hqp_bench.transition.betas import ONE_MINUS_S, S, Beta, BetaKind
from hqp_bench.transition.specs import Entry, Spec

# β slots of ``prm`` (after the kernel's header: tolerances and damping): 1, 0, s, 1 - s,
# then the avoidance rows' and the singular splits' (TickProgram.group_slot, .split_slot)
ONE_SLOT, ZERO_SLOT, S_SLOT, ONE_MINUS_S_SLOT = (PRM_HEADER, PRM_HEADER + 1, PRM_HEADER + 2,
                                                 PRM_HEADER + 3)
FIRST_FREE = PRM_HEADER + 4

AVOID_KEY = ("avoid", "")


def block_key(entry: Entry, avoid: str) -> tuple[str, str]:
    """Which block of rows a level reads: a task's rows, its rotated (split) rows, or the
    avoidance rows."""
    if entry.task == avoid:
        return AVOID_KEY
    return ("rot" if entry.rows else "task", entry.task)


def reference_weight_beta(entry: Entry) -> Beta | None:
    """The β whose slot holds the weight ``w = 1 - β`` of ``entry``'s offset cascade (the
    kernel widens that cascade's torque-limit rows by ``1 / w``; :func:`~hqp_bench.transition.
    specs.reference_weight`): the complement of a transition entry's own β (s ↔ 1 - s); None
    for an avoidance or singular-split entry (per-row β) and for ``ZERO``, which pass on the
    weight of the cascade they belong to. (The kernel reads ``w = s`` where the reference path computes
    ``1.0 - (1.0 - s)``.)"""
    return _COMPLEMENT.get(entry.beta)


_COMPLEMENT = {S: ONE_MINUS_S, ONE_MINUS_S: S}


def _common_prefix(a: Spec, b: Spec) -> int:
    i = 0
    for x, y in zip(a, b):
        if x != y:
            break
        i += 1
    return i


class TickProgram:
    """The kernel tables and buffers of one tick structure (see the module docstring).

    ``roots``: the specs (built from :class:`~hqp_bench.transition.betas.BetaSlots`) whose
    solutions the tick wants (one, or several that the
    tick's strategy combines, e.g. the old and the new stack of ``interpolate``);
    ``block_rows[key]``: the row count of each block
    (a task's, a task's rotated rows, the avoidance rows); ``n_kept[task]``: rows kept by a
    split task's ``ns`` entries; ``mh``: hard rows; ``n_group``/``n_split``: β slots of the
    avoidance rows and the singular splits.
    """

    def __init__(self, roots: Iterable[Spec], block_rows: dict[tuple[str, str], int],
                 n_kept: dict[str, int], n: int, mh: int, avoid: str, n_group: int,
                 n_split: int) -> None:
        self.n = n
        self.group_slot = FIRST_FREE
        self.split_slot = FIRST_FREE + n_group
        self.n_group, self.n_split = n_group, n_split
        # blocks: the tick's rows, written by the controller; then the hard rows
        self.blocks: dict[tuple[str, str], tuple[int, int]] = {}
        r = 0
        for key, m in block_rows.items():
            self.blocks[key] = (r, m)
            r += m
        self.hard_start, self.mh = r, mh
        r += mh
        # the cascades, numbered as they are first met (an offset after the spec using it);
        # a cascade is a spec and the weight slot of its hard rows (reference_weight_slot)
        ids: dict[tuple[Spec, int], int] = {}

        def ref_slot(e: Entry, parent: int) -> int:
            # without hard rows there is nothing to widen: every cascade has weight 1
            if not mh:
                return ONE_SLOT
            w = reference_weight_beta(e)
            return parent if w is None else self.slot(w)

        specs: list[Spec] = []
        weights: list[int] = []

        def number(spec: Spec, weight: int) -> int:
            c = ids.get((spec, weight))
            if c is None:
                c = ids[(spec, weight)] = len(specs)
                specs.append(spec)
                weights.append(weight)
                for e in spec:
                    if e.offset is not None:
                        number(e.offset, ref_slot(e, weight))
            return c

        self.roots = np.array([number(s, ONE_SLOT) for s in roots], dtype=np.int64)
        C = len(specs)
        meta = np.zeros((C, META_COLUMNS), dtype=np.int64)
        lv_cols, rmap, refmap = [], [], []
        n_lv = n_ref = 0
        max_levels = max_rows = 0
        for c, (spec, weight) in enumerate(zip(specs, weights)):
            starts, ref_of, known = [0], [], {}
            g0 = len(rmap)
            for e in spec:
                b0, bm = self.blocks[block_key(e, avoid)]
                m = n_kept[e.task] if e.rows == "ns" else bm
                if e.offset is None:
                    betas = (ONE_SLOT,) * m
                    ref_of.append(-1)
                else:
                    beta = e.beta if isinstance(e.beta, tuple) else (e.beta,) * m
                    if len(beta) != m:
                        raise ValueError(f"{e.task}: {len(beta)} β for {m} rows")
                    betas = tuple(self.slot(b, e.task) for b in beta)
                    ref = (e.offset, ref_slot(e, weight))
                    k = known.get(ref)
                    if k is None:
                        k = known[ref] = len(known)
                        refmap.append(ids[ref])
                    ref_of.append(k)
                rmap.extend((b0 + i, betas[i]) for i in range(m))
                starts.append(starts[-1] + m)
            L, M = len(spec), starts[-1]
            ref_of.append(-1)
            # slot c; start: the longest prefix solved this call (-2)
            meta[c] = meta_row(first_row=r, rows=M, first_level=n_lv, levels=L, first_ref=n_ref,
                               refs=len(known), first_rmap=g0, hard_rows=mh,
                               hard_start=self.hard_start, slot=c, weight_slot=weight)
            lv_cols.append((starts, ref_of))
            r += M
            n_lv += L + 1
            n_ref += len(known)
            max_levels, max_rows = max(max_levels, L), max(max_rows, M)
        self.lv = np.zeros((4, n_lv), dtype=np.int64)
        for c, (starts, ref_of) in enumerate(lv_cols):
            a = meta[c, META_FIRST_LEVEL]
            self.lv[0, a:a + len(starts)] = starts
            self.lv[1, a:a + len(ref_of)] = ref_of
        self.meta = meta
        self.rmap = np.array(rmap, dtype=np.int64).reshape(-1, 2)
        self.refmap = np.array(refmap, dtype=np.int64)
        # (the kernel shares a prefix only between cascades of equal reference weight)
        self.pref = np.array([[_common_prefix(a, b) for b in specs] for a in specs],
                             dtype=np.int64).reshape(C, C)
        self.rows = np.zeros((r, n))
        self.fb = np.zeros((5, r))
        self.refx = np.zeros((n_ref, n + 1))
        self.xs = np.zeros((C, n))
        self.prm = np.zeros(FIRST_FREE + n_group + n_split)
        self.prm[ONE_SLOT] = 1.0
        self.out = np.zeros(6 + C, dtype=np.int64)
        # q̈ and τ of a one-root program run with the dynamics; [2, 0]: the largest
        # |τ_i| / τ_max,i of the reference cascades solved (0: none; ReferenceUse)
        self.tq = np.zeros((3, n))
        self.specs = specs
        # whether the program has reference cascades (solved with widened torque limits)
        self.has_references = any(w != ONE_SLOT for w in weights)
        # the views the controller writes each tick: (kind, task, A, lower, upper) per block
        self.views = [(kind, name) + self.block_views((kind, name)) for kind, name in self.blocks]
        self.hard = self.hard_views()
        self.n_cascades, self.max_levels = C, max_levels
        self.max_rows = max_rows + mh  # inherited rows of a cascade: at most its own + hard
        self._call: tuple | None = None  # run's bound arguments (bind)

    def slot(self, beta: Beta, task: str = "") -> int:
        """The ``prm`` slot of a β reference (``task``: the entry's, for the message)."""
        if not isinstance(beta, Beta):
            raise TypeError(f"{task}: β {beta!r} is a value, not a reference to a β slot (build "
                            "a tick program's specs from BetaSlots)")
        kind = beta.kind
        if kind is BetaKind.ONE:
            return ONE_SLOT
        if kind is BetaKind.ZERO:
            return ZERO_SLOT
        if kind is BetaKind.S:
            return S_SLOT
        if kind is BetaKind.ONE_MINUS_S:
            return ONE_MINUS_S_SLOT
        i, n = beta.index, self.n_group if kind is BetaKind.AVOIDANCE else self.n_split
        if not 0 <= i < n:
            raise ValueError(f"{task}: {beta!r} beyond the program's {n} {kind.value} slots")
        return (self.group_slot if kind is BetaKind.AVOIDANCE else self.split_slot) + i

    def hard_views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The hard rows' A, lower and upper, to be written each tick."""
        a, b = self.hard_start, self.hard_start + self.mh
        return self.rows[a:b], self.fb[0, a:b], self.fb[1, a:b]

    def block_views(self, key: tuple[str, str]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A block's rows, lower and upper bounds (``lower <= A q̈ <= upper``), or None."""
        hit = self.blocks.get(key)
        if hit is None:
            return None
        a, m = hit
        return self.rows[a:a + m], self.fb[0, a:a + m], self.fb[1, a:a + m]

    def run(self, kernel, workspace, M: np.ndarray = NO_DYNAMICS[0],
            h: np.ndarray = NO_DYNAMICS[1], tau_max: np.ndarray = NO_DYNAMICS[2]) -> int:
        """One kernel call: every cascade of the tick, its temporaries in the workspace's
        scratch arenas (repeated with larger ones if they are too small:
        :meth:`~hqp_bench.kernels.workspace.Workspace.call`). With the dynamics ``M``, ``h`` (eq. 6)
        and the torque limits ``tau_max`` (or an empty array: none), the kernel writes the
        hard rows itself and, for a one-root program, the tick's q̈ and τ into :attr:`tq`
        (without them: the hard rows as written, no τ).
        Returns the kernel's status.

        The call's arguments are bound once (:meth:`bind`) and made again when one of the
        arrays that are not the program's own is another object than last time: the
        workspace's buffers (replaced when they grow), its arenas, ``M``, ``h``, ``tau_max``
        (the controller passes the robot model's own arrays on every tick)."""
        call = self._call
        if (call is None or call[0] is not kernel or call[1] is not workspace.sX
                or call[2] is not workspace.scratch or call[3] is not workspace.iscratch
                or call[4] is not M or call[5] is not h or call[6] is not tau_max):
            self.bind(kernel, workspace, M, h, tau_max)
            call = self._call
        try:
            call[7](*call[8])
        except ArenaFull:  # the arenas grow and the call is repeated (Workspace.call)
            workspace.call(call[7], *call[8][:-3])
        return int(self.out[0])

    def bind(self, kernel, workspace, M: np.ndarray = NO_DYNAMICS[0],
             h: np.ndarray = NO_DYNAMICS[1], tau_max: np.ndarray = NO_DYNAMICS[2]) -> tuple:
        """``(entry, args)``: ``run_program``'s arguments for this program in ``workspace``
        (grown for it; the arenas and the helpers' addresses last) and its compiled overload
        for their types (:func:`~hqp_bench.kernels.build.compiled_overload`), which checks
        no type. That is safe because every argument stays the same object until :meth:`run`
        sees another and binds again: the program's tables are made once, the workspace
        replaces its buffers and arenas when they grow (never another type into the same
        object), and the dynamics are the caller's."""
        workspace.ensure(self.n_cascades, self.max_levels, self.max_rows)
        w = workspace
        args = (self.rows, self.fb, self.lv, self.rmap, self.refx, self.xs, self.meta,
                self.pref, self.refmap, self.roots, w.sX, w.sZ, w.sI, w.sC, w.sCb, self.prm,
                self.out, M, h, tau_max, self.tq, w.scratch, w.iscratch, helper_at)
        entry = compiled_overload(kernel.run_program, args)
        self._call = (kernel, w.sX, w.scratch, w.iscratch, M, h, tau_max, entry, args)
        return entry, args

    @property
    def n_qp(self) -> int:
        return int(self.out[3])

    def x(self, root: int = 0) -> np.ndarray:
        return self.xs[self.roots[root]]
