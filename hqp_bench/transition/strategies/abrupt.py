"""``abrupt``: the paper's "without transition". The new stack takes over on the change's
start tick (a torque step), whatever the change's duration."""

from __future__ import annotations

from typing import Callable

from hqp_bench.transition.specs import Spec
from hqp_bench.transition.strategies.base import Strategy, register_strategy


@register_strategy
class Abrupt(Strategy):
    name = "abrupt"
    instant = True

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (new,)  # (an instant change has no transition tick; the new stack, if asked)
