"""``idv``: ref. [8] of the paper (Mansard et al.), intermediate desired values. The control
structure is fixed for the whole change: every task that moves is present twice, a *departing*
copy at its old level and an *arriving* copy at its new one, and the change is carried out only
through their desired values. A copy's desired value is ``β · its own + (1 - β) · J q̈¬``, with
``q̈¬`` the solution of the same structure without that copy, whose own copies take their
intermediate values the same way: one cascade per subset of the moving copies (the paper's
"n! operations of pseudo-inverse", here 2^m cascades for m copies, fewer where a copy's level
has no freedom left). β rises from 0 to 1 for an arriving copy and falls for a departing one.

An insertion or a removal moves one copy: the structure is the blended cascade of eq. 11, so
there [8] and the paper's method coincide. [8] is hard to use with inequality tasks (the paper,
Sec. I-A): a controller with avoidance rows is not applicable.

Endpoints: at s = 0 the departing copies and the kept tasks are the old stack in its order and
every arriving copy is pinned at the value the rest gives it, which is the old solution; at
s = 1 the same holds for the new stack (the argument of docs/transitions.md, "Why the endpoints
are exact").
"""

from __future__ import annotations

from typing import Callable

from hqp_bench.transition.betas import ONE_MINUS_S, S, BetaSource
from hqp_bench.transition.plans import KEEP, TransitionPlan
from hqp_bench.transition.specs import Entry, Spec, beta_source
from hqp_bench.transition.strategies.base import StackFacts, Strategy, register_strategy

ARRIVING, DEPARTING, KEPT = "arriving", "departing", "kept"


def fixed_structure(plan: TransitionPlan) -> tuple[tuple[str, str], ...]:
    """The copies ``(task, role)`` of the change's fixed structure, highest first: the kept
    tasks and the departing copies in the old order, the kept tasks and the arriving copies in
    the new order (arriving copies before departing ones where both orders allow)."""
    old = [(t, KEPT if plan.kind[t] == KEEP else DEPARTING) for t in plan.old]
    new = [(t, KEPT if plan.kind[t] == KEEP else ARRIVING) for t in plan.new]
    out: list[tuple[str, str]] = []
    i = j = 0
    while i < len(old) or j < len(new):
        if j < len(new) and new[j][1] == ARRIVING:
            out.append(new[j])
            j += 1
        elif i < len(old) and old[i][1] == DEPARTING:
            out.append(old[i])
            i += 1
        else:  # both at the same kept task (kept tasks keep their relative order)
            out.append(old[i])
            i += 1
            j += 1
    return tuple(out)


def idv_spec(plan: TransitionPlan, betas: BetaSource | float) -> Spec:
    """The fixed structure, each moving copy offset by the structure without it (recursively);
    an arriving copy blended with β = s, a departing one with 1 - s, each plain where its β is
    full (``betas``: :func:`~hqp_bench.transition.specs.blended_spec`)."""
    betas = beta_source(betas)
    copies = fixed_structure(plan)
    memo: dict[frozenset, Spec] = {}

    def without(removed: frozenset) -> Spec:
        spec = memo.get(removed)
        if spec is not None:
            return spec
        out = []
        for i, (task, role) in enumerate(copies):
            if i in removed:
                continue
            ref = S if role == ARRIVING else ONE_MINUS_S
            if role == KEPT or betas.full(ref):
                out.append(Entry(task))
            else:
                out.append(Entry(task, betas.beta(ref), without(removed | {i})))
        spec = memo[removed] = tuple(out)
        return spec

    return without(frozenset())


@register_strategy
class IntermediateDesiredValues(Strategy):
    name = "idv"

    def applicable(self, old: tuple[str, ...], new: tuple[str, ...], facts: StackFacts) -> str:
        if facts.inequality:
            return ("[8] is hard to use with inequality tasks (the paper, Sec. I-A); this "
                    f"controller has inequality tasks ({', '.join(facts.inequality)})")
        if facts.split:
            return ("the singular split (eqs. 20-22) is not combined with the fixed structure "
                    f"of [8] here ({', '.join(facts.split)})")
        return ""

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        raise NotImplementedError("idv builds its cascade from the plan (roots_of)")

    def roots_of(self, plan: TransitionPlan, betas: BetaSource, old: Spec, new: Spec,
                 blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (idv_spec(plan, betas),)
