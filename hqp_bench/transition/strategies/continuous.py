"""``continuous``: the paper's method. Each transition tick solves the blended cascade of eqs.
11-17 (its offset cascades, the old and the new stack, come with it); its solution is q̈."""

from __future__ import annotations

from typing import Callable

from hqp_bench.transition.specs import Spec
from hqp_bench.transition.strategies.base import Strategy, register_strategy


@register_strategy
class Continuous(Strategy):
    name = "continuous"
    damped = True

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (blended(),)
