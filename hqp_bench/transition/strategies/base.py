"""What a transition strategy is, and the registry of strategies by name.

A strategy says how the controller carries out a stack change (a
:class:`~hqp_bench.transition.plans.TransitionPlan` at profile value s): which cascades a tick
of the transition solves (its *roots*; the offset cascades they need come with them) and how
their solutions make the tick's q̈. One module per strategy, each registered here with
:func:`register_strategy`; the scenario schema, the controller and the CLI read the registry.
"""

from __future__ import annotations

from typing import Callable, ClassVar, Sequence

import numpy as np

from hqp_bench.transition.specs import Spec


class Strategy:
    """A way to carry out a stack change (subclass, set ``name``, register).

    ``instant``: the change takes effect on its start tick, whatever its duration (no
    transition ticks at all: the new stack at once). ``damped``: the roots are damped near a
    rank loss during the transition (:mod:`hqp_bench.qp.damping`, ``blend_strength``).
    """

    name: ClassVar[str]
    instant: ClassVar[bool] = False
    damped: ClassVar[bool] = False

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        """The cascades a transition tick solves: ``old`` and ``new`` are the two stacks as
        plain cascades (avoidance level and singular split included), ``blended()`` builds the
        blended cascade of eqs. 11-17 (the same wrapping) when the strategy wants it."""
        raise NotImplementedError

    def combine(self, s: float, xs: Sequence[np.ndarray]) -> np.ndarray:
        """The tick's q̈ from the roots' solutions ``xs`` (in the order of :meth:`roots`) at
        profile value ``s``. A single root is the answer itself."""
        return xs[0]


STRATEGY_REGISTRY: dict[str, Strategy] = {}


def register_strategy(cls: type[Strategy]) -> type[Strategy]:
    """Class decorator: register one instance of ``cls`` under ``cls.name``."""
    if cls.name in STRATEGY_REGISTRY:
        raise ValueError(f"transition strategy {cls.name!r} is registered twice")
    STRATEGY_REGISTRY[cls.name] = cls()
    return cls


def strategy(name: str) -> Strategy:
    """The registered strategy ``name`` (a ValueError that lists the registered ones)."""
    found = STRATEGY_REGISTRY.get(name)
    if found is None:
        raise ValueError(f"unknown strategy {name!r}; choose one of {list(STRATEGY_REGISTRY)}")
    return found


__all__ = ["Strategy", "STRATEGY_REGISTRY", "register_strategy", "strategy"]
