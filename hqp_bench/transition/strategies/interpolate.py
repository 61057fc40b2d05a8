"""``interpolate``: ref. [7] of the paper. Each transition tick solves the old and the new stack
and blends their solutions, ``q̈ = (1 - s) q̈_old + s q̈_new``: no priority holds during the
change, and each stack's own jumps (with the torque limits as hard rows) pass through."""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from hqp_bench.transition.specs import Spec
from hqp_bench.transition.strategies.base import Strategy, register_strategy


@register_strategy
class Interpolate(Strategy):
    name = "interpolate"

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (old, new)

    def combine(self, s: float, xs: Sequence[np.ndarray]) -> np.ndarray:
        return (1.0 - s) * xs[0] + s * xs[1]
