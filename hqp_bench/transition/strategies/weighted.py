"""``weighted``: soft priorities, as weighted whole-body controllers (TSID and the like) do a
change. During the transition every task of the old and the new stack is in one weighted
least-squares level (:mod:`.merged`: slack weight ``LEVEL_RATIO ** position``, ramped from the
old order to the new, an inserted or removed task ramped with its β); the torque limits stay
hard rows. Outside a transition the controller's strict stack runs, so the change starts and
ends with the step between the strict and the weighted solution.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hqp_bench.transition.strategies.base import (StackFacts, Strategy, StrategyTick,
                                                  register_strategy)
from hqp_bench.transition.strategies.merged import position, ramped_weight, solve_with_merged

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import CascadeState


@register_strategy
class Weighted(Strategy):
    name = "weighted"
    solves_itself = True

    def applicable(self, old: tuple[str, ...], new: tuple[str, ...], facts: StackFacts) -> str:
        if facts.inequality or facts.split:
            return ("the weighted level takes the stack's equality tasks only; this controller "
                    f"has avoidance rows or singular splits ({', '.join(facts.inequality + facts.split)})")
        return ""

    def solve(self, tick: StrategyTick) -> "CascadeState":
        plan = tick.plan
        order = plan.order
        weights = [ramped_weight(position(plan.old, n), position(plan.new, n), tick.s)
                   for n in order]
        return solve_with_merged(tick, self.name, (), order, weights, ())
