"""The cascades a controller tick solves, as specs (:mod:`hqp_bench.transition.specs`): the
plain stack, or during a transition the roots of its strategy (the paper's blended cascade of
eqs. 11-17 and the offset cascades it is pulled towards), each under the avoidance level
(Sec. IV) and with the singular splits of eqs. 21-22 applied."""

from __future__ import annotations

from hqp_bench.control.avoidance_level import AVOID
from hqp_bench.transition.betas import BetaSource, split_beta
from hqp_bench.transition.specs import Spec, blended_spec, plain_spec, split_spec, with_group
from hqp_bench.transition.strategies import Strategy


def tick_specs(stack: tuple[str, ...], running, betas: BetaSource, n_group: int,
               split: dict[str, tuple[int, int]]) -> tuple[tuple[Spec, ...], Strategy | None]:
    """The cascades of a tick (the roots) and the strategy that combines their solutions
    (None: no transition, the one root is the plain ``stack``). ``running``: the running
    transition (the schedule's, None: none); ``n_group`` avoidance rows; ``split[task] =
    (kept, singular)`` rows of the split tasks (the j-th one's β: ``split_beta(j)``); their β
    and s from ``betas``: the tick's :class:`~hqp_bench.transition.betas.BetaValues` (the
    reference path) or a program's :class:`~hqp_bench.transition.betas.BetaSlots`."""
    split = {name: (kept, sing, split_beta(j))
             for j, (name, (kept, sing)) in enumerate(split.items())}

    def wrap(spec: Spec) -> Spec:
        spec = split_spec(spec, split, betas)
        return with_group(AVOID, n_group, betas, spec, spec)

    if running is None:
        return (wrap(plain_spec(stack)),), None
    plan = running.plan
    old, new = plain_spec(plan.old), plain_spec(plan.new)

    def blended() -> Spec:
        # the group level is offset by the blended cascade without it, while the blended
        # tasks are offset by the old/new stacks *with* it (exact endpoints, see docs)
        inner = split_spec(blended_spec(plan, betas, split_spec(old, split, betas),
                                        split_spec(new, split, betas)), split, betas)
        body = inner if not n_group else split_spec(
            blended_spec(plan, betas, wrap(old), wrap(new)), split, betas)
        return with_group(AVOID, n_group, betas, inner, body)

    strat = running.strategy
    return strat.roots_of(plan, betas, wrap(old), wrap(new), blended), strat


__all__ = ["tick_specs"]
