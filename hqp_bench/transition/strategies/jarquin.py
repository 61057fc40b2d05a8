"""``jarquin``: ref. [9] of the paper (Jarquín et al.). The levels whose order changes are merged
into one level for the transition, and their slack weights are ramped from the old order to the
new one (:mod:`.merged`); the levels above and below stay strict, the torque limits hard.

[9] swaps two consecutive levels; a reorder of a longer contiguous block (swap3's first and
last changes) merges the whole block, the same idea. It cannot insert or remove a task, and it
cannot handle inequality tasks (the paper, Sec. I-A): those changes are not applicable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hqp_bench.transition.strategies.base import (StackFacts, Strategy, StrategyTick,
                                                  register_strategy)
from hqp_bench.transition.strategies.merged import ramped_weight, solve_with_merged

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import CascadeState


def changed_block(old: tuple[str, ...], new: tuple[str, ...]) -> tuple[int, int]:
    """``(i, j)``: the levels ``old[i:j]`` are reordered into ``new[i:j]``, the rest is equal
    (old and new hold the same tasks)."""
    i = 0
    while old[i] == new[i]:
        i += 1
    j = len(old)
    while old[j - 1] == new[j - 1]:
        j -= 1
    return i, j


@register_strategy
class Jarquin(Strategy):
    name = "jarquin"
    solves_itself = True

    def applicable(self, old: tuple[str, ...], new: tuple[str, ...], facts: StackFacts) -> str:
        if facts.inequality:
            return ("[9] cannot handle inequality tasks (the paper, Sec. I-A); this controller "
                    f"has inequality tasks ({', '.join(facts.inequality)})")
        if set(old) != set(new):
            return (f"[9] swaps priorities; {' < '.join(old)} -> {' < '.join(new)} inserts or "
                    "removes a task")
        if facts.split:
            return ("the singular split (eqs. 20-22) is not combined with a merged level "
                    f"({', '.join(facts.split)})")
        return ""

    def solve(self, tick: StrategyTick) -> "CascadeState":
        old, new = tick.plan.old, tick.plan.new
        i, j = changed_block(old, new)
        block = old[i:j]
        weights = [ramped_weight(p - i, new.index(name) - i, tick.s)
                   for p, name in enumerate(block, start=i)]
        return solve_with_merged(tick, self.name, old[:i], block, weights, old[j:])
