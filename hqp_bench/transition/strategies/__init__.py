"""Transition strategies, one module each (:mod:`.continuous`, :mod:`.abrupt`,
:mod:`.interpolate`, :mod:`.jarquin`, :mod:`.idv`, :mod:`.weighted`), registered by name in :data:`STRATEGY_REGISTRY` (:mod:`.base`).

A new strategy is one module: a :class:`Strategy` subclass with ``@register_strategy``, imported
below; the scenario schema's ``strategy`` keys, the controller and ``hqp-bench`` take it from
the registry.
"""

from hqp_bench.transition.strategies.base import (STRATEGY_REGISTRY, NotApplicable, StackFacts,
                                                  Strategy, StrategyTick, register_strategy,
                                                  strategy)
# registered in this order (the order of the schema's choices and of the messages)
from hqp_bench.transition.strategies import continuous  # noqa: F401, E402, I001
from hqp_bench.transition.strategies import abrupt  # noqa: F401, E402, I001
from hqp_bench.transition.strategies import interpolate  # noqa: F401, E402, I001
from hqp_bench.transition.strategies import jarquin  # noqa: F401, E402, I001
from hqp_bench.transition.strategies import idv  # noqa: F401, E402, I001
from hqp_bench.transition.strategies import weighted  # noqa: F401, E402, I001

#: the registered names, in registration order (the scenario schema's choices)
STRATEGIES: tuple[str, ...] = tuple(STRATEGY_REGISTRY)

__all__ = ["NotApplicable", "STRATEGIES", "STRATEGY_REGISTRY", "StackFacts", "Strategy",
           "StrategyTick", "register_strategy", "strategy"]
