"""The cascade solver: solves cascade specs (:mod:`hqp_bench.transition.specs`) for one tick,
the offset cascades first, every cascade at most once per tick, and every prefix shared by
several cascades once; through the compiled core or the numpy reference.

An offset (reference) cascade of a transition entry is solved with the torque limits widened by
``1 / w``, ``w = 1 - β`` the weight of its solution in the blended rows
(:func:`~hqp_bench.transition.specs.reference_weight`); cascades of different weights have
different hard rows and share no prefix. Its equality levels are damped near a rank loss by
``damping.strength(w)`` (:mod:`hqp_bench.qp.damping`; none at ``w = 1``), those of a cascade of
weight 1 by ``blend_damping`` (the blended cascade's, set by the controller; 0: exact).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from hqp_bench.kernels.codes import NEED_REF, SOLVED
from hqp_bench.kernels.workspace import stack
from hqp_bench.qp.damping import TransitionDamping
from hqp_bench.qp.hqp import CascadeState, HierarchicalQP, HQPStatus, Level
from hqp_bench.transition.specs import (Entry, Spec, blend_level, reference_weight, two_sided_rows,
                                       widened_hard)



LevelSource = Callable[[Entry], Level]


@dataclass
class CascadeSolver:
    """Solves cascade specs for one tick; every spec and every shared prefix at most once.

    ``levels(entry)`` returns the *unblended* level of an entry's task (rows selected); the
    solver applies the blending. Cascades are warm-started per role (``slot``) across ticks.
    Solved prefixes are kept in a trie (one dictionary per depth, keyed by entry), so finding
    the longest solved prefix of a spec costs one lookup per level.

    A blended entry reached with no freedom left cannot move the solution, so its offset
    cascade is not solved for it (the three-task swap skips a whole cascade that way on most
    ticks) and the level is recorded with its own, unblended bounds: its slack in
    :attr:`CascadeState.slacks` is then measured against those bounds.
    """

    hqp: HierarchicalQP
    hard: Level | None
    levels: LevelSource
    # per reference weight (1.0: the applied cascade): the trie of solved prefixes
    # (entry -> (state, children)) and the state before any level
    _trie: dict = field(default_factory=dict)
    _root: dict = field(default_factory=dict)
    _solutions: dict = field(default_factory=dict)
    n_qp: int = 0
    n_backend_qp: int = 0
    # the compiled core's, per weight: entry -> ((slot, depth) of its snapshot, children)
    _ctrie: dict = field(default_factory=dict)
    _croot: dict = field(default_factory=dict)
    _k: int = 0  # kernel slots used this tick
    _hard_rows: tuple | None = None  # the hard rows as the kernel reads them
    # False: the reference core even when ``hqp`` is compiled (the controller's path for a tick
    # its compiled tick program did not settle: the same kernel would not settle it either)
    compiled: bool = True
    # the damping of the reference cascades (the default's; NO_DAMPING: exact references)
    damping: TransitionDamping = field(default_factory=TransitionDamping)
    # Λ² of the cascades of weight 1 this tick (the blended cascade of a running transition)
    blend_damping: float = 0.0
    # whether the hard rows have rows a reference widens (else a reference is the plain cascade)
    _widens: bool = field(init=False)

    def __post_init__(self) -> None:
        self._widens = self.hard is not None and bool(two_sided_rows(self.hard).any())

    def solve(self, spec: Spec, slot: str = "main",
              weight: float = 1.0) -> "CascadeState | CompiledState":
        """The cascade ``spec``; ``weight`` < 1: as the reference cascade of that weight (its
        torque limits widened by ``1 / weight``)."""
        if weight < 1.0 and not self._widens:
            weight = 1.0  # no two-sided hard rows to widen: a reference is the plain cascade
        done = self._solutions.get((spec, weight))
        if done is not None:
            return done
        if self.compiled and self.hqp.core == "compiled":
            state = self._solve_compiled(spec, slot, weight)
            if state is not None:
                self._solutions[(spec, weight)] = state
                return state
        return self._solve_reference(spec, slot, weight)

    def solved(self):
        """((spec, weight), state) of every cascade solved this tick."""
        return self._solutions.items()

    def _hard_of(self, weight: float) -> Level | None:
        return widened_hard(self.hard, weight)

    def _solve_compiled(self, spec: Spec, slot: str, weight: float) -> "CompiledState | None":
        """The cascade by the compiled kernel: one call from the longest prefix another cascade
        of this tick (of the same weight) has solved (its snapshot), one more after each offset
        cascade the kernel turns out to need. None when the kernel cannot settle it (the
        reference core then solves it, with the QP backend)."""
        hqp = self.hqp
        levels = [self.levels(e) for e in spec]
        if self._k == 0:
            hqp.check_columns([], self.hard)
        hqp.check_columns(levels, None)
        # offsets: one solution row per distinct offset cascade (spec and weight)
        ref_specs: list[tuple[Spec, float]] = []
        ref_ids = []
        known: dict[tuple[Spec, float], int] = {}
        for e in spec:
            off = e.offset
            if off is None:
                ref_ids.append(-1)
            else:
                key = (off, reference_weight(e, weight))
                r = known.get(key)
                if r is None:
                    r = known[key] = len(ref_specs)
                    ref_specs.append(key)
                ref_ids.append(r)
        k = self._k
        self._k += 1
        if self._hard_rows is None:
            self._hard_rows = hqp.hard_block(self.hard)
        # a reference: the kernel widens its hard rows and damps its levels (weight < 1)
        c = stack(levels, self._hard_rows, hqp.n, k, spec, ref_ids, len(ref_specs), weight)
        # (slot, depth) of the longest solved prefix; None: start from the hard rows
        trie = self._ctrie.setdefault(weight, {})
        src, node, i = _longest_prefix(trie, spec, self._croot.get(weight))
        n = len(spec)
        src_k, src_j = src if src is not None else (-1, 0)
        j0 = i
        withheld = 0.0
        while True:
            info = hqp.run_compiled(c, src_k, src_j, j0, self.damping, self.blend_damping)
            withheld = max(withheld, c.tq[2, 1])
            status, at, need, nqp = info.tolist()  # one conversion to Python ints
            if src_k < 0:
                self._croot[weight] = (k, 0)
            reached = at if status == NEED_REF else (n if status == SOLVED else -1)
            if reached < 0:
                hqp.n_reference += 1
                return None
            self.n_qp += nqp
            for d in range(j0, reached):  # the prefixes solved: snapshots d+1 of slot k
                child: dict = {}
                node[spec[d]] = ((k, d + 1), child)
                node = child
            if status == 0:
                return CompiledState(c, levels, spec, withheld)
            ref_spec, ref_weight = ref_specs[need]
            ref = self.solve(ref_spec, slot=_offset_slot(slot, spec[at]), weight=ref_weight)
            if not ref.ok:
                st = CompiledState(c, levels, spec, withheld)
                st.status, st.failed_level = ref.status, at
                st.message = f"offset cascade failed: {ref.message}"
                return st
            c.set_ref(need, ref.x)
            src_k, src_j, j0 = k, at, at

    def _solve_reference(self, spec: Spec, slot: str, weight: float) -> CascadeState:
        state = self._root.get(weight)
        if state is None:
            # one tick's levels are never modified while it is solved: share factorisations
            state = self._root[weight] = self.hqp.begin(
                self._hard_of(weight), slot, share_factorisations=True,
                damping=self.damping.strength(weight) if weight < 1.0 else self.blend_damping,
                band=self.damping.band)
            self._count(None, state)
        # Longest prefix already solved this tick.
        state, node, i = _longest_prefix(self._trie.setdefault(weight, {}), spec, state)
        n = len(spec)
        for i in range(i, n):
            entry = spec[i]
            lvl = self.levels(entry)
            if entry.offset is not None and state.ok and state.Z.shape[1] > 0:
                ref = self.solve(entry.offset, slot=_offset_slot(slot, entry),
                                 weight=reference_weight(entry, weight))
                if not ref.ok:
                    state = state.copy().failed(ref.status, i, f"offset cascade failed: {ref.message}")
                    break
                lvl = blend_level(lvl, entry.beta, ref.x)
            before = state
            state = self.hqp.push(state, lvl, slot)
            self._count(before, state)
            child: dict = {}
            node[entry] = (state, child)
            node = child
        before = state
        state = self.hqp.finish(state, slot)
        self._count(before, state)
        self._solutions[(spec, weight)] = state
        return state

    def _count(self, before: CascadeState | None, after: CascadeState) -> None:
        self.n_qp += after.n_qp - (before.n_qp if before else 0)
        self.n_backend_qp += after.n_backend - (before.n_backend if before else 0)


class CompiledState:
    """The outcome of one cascade solved by the compiled core (what the controller and the
    tests read of a :class:`~hqp_bench.qp.hqp.CascadeState`): ``x``, status, level solves,
    the freedom entering each level and, on demand, each level's slack against the bounds
    it was solved with (blended, or its own where no freedom was left)."""

    __slots__ = ("x", "status", "failed_level", "message", "n_backend", "withheld", "_c",
                 "_levels", "_spec")

    def __init__(self, c, levels: list[Level], spec: Spec, withheld: float = 0.0) -> None:
        self.x = c.x
        self.status = HQPStatus.SOLVED
        self.failed_level: int | None = None
        self.message = ""
        self.n_backend = 0
        self.withheld = withheld  # the largest share of a step its damping withheld
        self._c, self._levels, self._spec = c, levels, spec

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED

    @property
    def n_qp(self) -> int:
        return int(self._c.nqp.sum())

    @property
    def freedom(self) -> list[int]:
        return self._c.freedom.tolist()

    @property
    def names(self) -> list[str]:
        return [lvl.name for lvl in self._levels]

    @property
    def levels(self) -> list[Level]:
        """The levels as solved (blended bounds where the kernel blended them)."""
        c = self._c
        out = []
        for i, lvl in enumerate(self._levels):
            a, b = c.starts[i], c.starts[i + 1]
            out.append(Level.trusted(lvl.A, c.lo_b[a:b], c.hi_b[a:b], lvl.name))
        return out

    @property
    def slacks(self) -> list[np.ndarray]:
        bad = len(self._levels) if self.failed_level is None else self.failed_level
        return [lvl.slack(self.x) if i < bad else np.full(lvl.m, np.nan)
                for i, lvl in enumerate(self.levels)]


def _offset_slot(slot: str, entry: Entry) -> str:
    return f"{slot}>{entry.task}"


__all__ = ["CascadeSolver", "CompiledState"]


def _longest_prefix(trie: dict, spec: tuple, root: Any) -> tuple[Any, dict, int]:
    """Walk a trie of solved prefixes (entry -> (value, child trie)) along ``spec``: the value
    stored for the longest solved prefix (``root`` if none), its child trie and its length."""
    value, node, i = root, trie, 0
    while i < len(spec):
        hit = node.get(spec[i])
        if hit is None:
            break
        value, node = hit
        i += 1
    return value, node, i
