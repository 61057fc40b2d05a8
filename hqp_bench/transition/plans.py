"""Transition plans: for a change of stack, which task keeps its bounds, which arrives and
which departs, and in which order the blended cascade holds them (eqs. 11, 13-17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

KEEP, ARRIVE, DEPART = "keep", "arrive", "depart"


@dataclass(frozen=True)
class TransitionPlan:
    """How the blended cascade is built for a change from ``old`` to ``new`` (names, top first).

    ``order`` lists every task of old ∪ new in the blended cascade's priority order (the old
    stack's structure, with inserted tasks placed in it) and ``kind[name]`` says how each is
    blended:

    * ``depart`` (β: 1 → 0, offset by the new stack's solution): removed tasks, and every task
      that some task overtakes, i.e. a task above it in the new stack was not above it in the
      old one (the task moving down in eq. 17, T_k in eq. 13-16, the removal of eq. 11);
    * ``arrive`` (β: 0 → 1, offset by the old stack's solution): inserted tasks (eq. 11,
      T_k̂ in eq. 13-16) and tasks that overtake others without being overtaken (the task
      moving up in eq. 17);
    * ``keep``: tasks whose set of higher-priority tasks does not change.

    Why this reproduces both stacks exactly (docs/transitions.md): at β_start every task with
    full bounds (keep, depart) has above it in the blended cascade everything that was above
    it in the old stack, and arriving tasks are pinned to the old solution; at β_end the same
    holds for the new stack with departing tasks pinned to the new solution.
    """

    old: tuple[str, ...]
    new: tuple[str, ...]
    order: tuple[str, ...]
    kind: Mapping[str, str]

    @staticmethod
    def build(old: Sequence[str], new: Sequence[str]) -> "TransitionPlan":
        old, new = tuple(old), tuple(new)
        for label, seq in (("old", old), ("new", new)):
            if len(set(seq)) != len(seq):
                raise ValueError(f"{label} stack has a task twice: {list(seq)}")
        old_set, new_set = set(old), set(new)
        above_old = {t: set(old[:i]) & new_set for i, t in enumerate(old)}
        above_new = {t: set(new[:i]) & old_set for i, t in enumerate(new)}
        kind: dict[str, str] = {}
        for name in old:
            if name not in new_set or not above_new[name] <= above_old[name]:
                kind[name] = DEPART
            elif above_old[name] - above_new[name]:
                kind[name] = ARRIVE
            else:
                kind[name] = KEEP
        order = list(old)
        pos_new = {t: i for i, t in enumerate(new)}
        for name in new:
            if name in old_set:
                continue
            kind[name] = ARRIVE
            # As low as possible: just above the first full-at-end task that is below it in new.
            at = len(order)
            for i, other in enumerate(order):
                if kind[other] != DEPART and pos_new.get(other, -1) > pos_new[name]:
                    at = i
                    break
            order.insert(at, name)
        return TransitionPlan(old, new, tuple(order), kind)

    @property
    def moving(self) -> tuple[str, ...]:
        """The tasks that blend (arrive or depart)."""
        return tuple(t for t in self.order if self.kind[t] != KEEP)

    def betas(self, s: float) -> dict[str, float]:
        """β of every task in ``order`` at profile value s in [0, 1]."""
        out = {}
        for name in self.order:
            k = self.kind[name]
            out[name] = 1.0 if k == KEEP else (s if k == ARRIVE else 1.0 - s)
        return out


__all__ = ["KEEP", "ARRIVE", "DEPART", "TransitionPlan"]
