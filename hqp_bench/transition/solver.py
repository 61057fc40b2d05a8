"""The cascade solver: solves cascade specs (:mod:`hqp_bench.transition.specs`) for one tick,
the offset cascades first, every cascade at most once per tick, and every prefix shared by
several cascades once, level by level through the reference core
(:meth:`~hqp_bench.qp.hqp.HierarchicalQP.begin` / ``push`` / ``finish``). The compiled core
solves a tick's specs through a tick program instead (:mod:`hqp_bench.transition.program`;
:mod:`hqp_bench.transition.program_solver` for callers outside the controller).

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


from hqp_bench.qp.damping import TransitionDamping
from hqp_bench.qp.hqp import CascadeState, HierarchicalQP, Level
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
    # the damping of the reference cascades (the default's; NO_DAMPING: exact references)
    damping: TransitionDamping = field(default_factory=TransitionDamping)
    # Λ² of the cascades of weight 1 this tick (the blended cascade of a running transition)
    blend_damping: float = 0.0
    # whether the hard rows have rows a reference widens (else a reference is the plain cascade)
    _widens: bool = field(init=False)

    def __post_init__(self) -> None:
        self._widens = self.hard is not None and bool(two_sided_rows(self.hard).any())

    def solve(self, spec: Spec, slot: str = "main", weight: float = 1.0) -> CascadeState:
        """The cascade ``spec``; ``weight`` < 1: as the reference cascade of that weight (its
        torque limits widened by ``1 / weight``)."""
        if weight < 1.0 and not self._widens:
            weight = 1.0  # no two-sided hard rows to widen: a reference is the plain cascade
        done = self._solutions.get((spec, weight))
        if done is not None:
            return done
        return self._solve_reference(spec, slot, weight)

    def solved(self):
        """((spec, weight), state) of every cascade solved this tick."""
        return self._solutions.items()

    def _hard_of(self, weight: float) -> Level | None:
        return widened_hard(self.hard, weight)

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


def _offset_slot(slot: str, entry: Entry) -> str:
    return f"{slot}>{entry.task}"


__all__ = ["CascadeSolver"]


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
