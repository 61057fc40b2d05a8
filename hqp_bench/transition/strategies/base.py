"""What a transition strategy is, and the registry of strategies by name.

A strategy says how the controller carries out a stack change (a
:class:`~hqp_bench.transition.plans.TransitionPlan` at profile value s). Most name the cascades
a tick of the transition solves (its *roots*; the offset cascades they need come with them) and
how their solutions make the tick's q̈; the tick program solves those in one call. A strategy
whose tick is not a set of cascade specs (a merged, weighted level: ``jarquin``, ``weighted``)
sets ``solves_itself`` and solves its tick in :meth:`Strategy.solve` (the numpy path of
:class:`~hqp_bench.qp.hqp.HierarchicalQP`). One module per strategy, each registered here with
:func:`register_strategy`; the scenario schema, the controller and the CLI read the registry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, ClassVar, Sequence

import numpy as np

from hqp_bench.qp.problem import Level
from hqp_bench.transition.betas import BetaSource
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.registry import Registry
from hqp_bench.transition.specs import Spec

if TYPE_CHECKING:  # (the schema reads the registry: no solver imported for it)
    from hqp_bench.qp.hqp import CascadeState, HierarchicalQP


class NotApplicable(ValueError):
    """A strategy cannot carry out a requested change (the message says why)."""


@dataclass(frozen=True)
class StackFacts:
    """What a strategy may need to know of the controller to say whether it applies:
    the names of its inequality tasks (avoidance sources: their rows are inequalities) and of
    the tasks it may split (singularity avoidance, eqs. 20-22)."""

    inequality: tuple[str, ...] = ()
    split: tuple[str, ...] = ()


@dataclass
class StrategyTick:
    """One transition tick, for a strategy that solves it itself: the plan at profile value
    ``s``, each task's own level (``level(name)``: its rows, J̇q̇ moved to the bounds), the hard
    rows (torque limits, or None) and the solver whose numpy path it uses."""

    plan: TransitionPlan
    s: float
    level: Callable[[str], Level]
    hard: Level | None
    hqp: "HierarchicalQP"


class Strategy:
    """A way to carry out a stack change (subclass, set ``name``, register).

    ``instant``: the change takes effect on its start tick, whatever its duration (no
    transition ticks at all: the new stack at once). ``damped``: the roots are damped near a
    rank loss during the transition (:mod:`hqp_bench.qp.damping`, ``blend_strength``).
    ``solves_itself``: the tick is solved by :meth:`solve` instead of :meth:`roots`.
    """

    name: ClassVar[str]

    def __repr__(self) -> str:
        return type(self).__name__
    instant: ClassVar[bool] = False
    damped: ClassVar[bool] = False
    solves_itself: ClassVar[bool] = False

    def applicable(self, old: tuple[str, ...], new: tuple[str, ...], facts: StackFacts) -> str:
        """Why the change ``old -> new`` is beyond this strategy ('' when it applies)."""
        return ""

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        """The cascades a transition tick solves: ``old`` and ``new`` are the two stacks as
        plain cascades (avoidance level and singular split included), ``blended()`` builds the
        blended cascade of eqs. 11-17 (the same wrapping) when the strategy wants it."""
        raise NotImplementedError

    def roots_of(self, plan: TransitionPlan, betas: BetaSource, old: Spec, new: Spec,
                 blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        """:meth:`roots`, for a strategy that builds its cascades from the plan itself, its β
        taken from ``betas`` (:mod:`hqp_bench.transition.betas`: the tick's values, or a tick
        program's slots)."""
        return self.roots(old, new, blended)

    def combine(self, s: float, xs: Sequence[np.ndarray]) -> np.ndarray:
        """The tick's q̈ from the roots' solutions ``xs`` (in the order of :meth:`roots`) at
        profile value ``s``. A single root is the answer itself."""
        return xs[0]

    def solve(self, tick: StrategyTick) -> "CascadeState":
        """The tick's solution (``solves_itself`` strategies; its ``x`` is q̈)."""
        raise NotImplementedError


STRATEGY_REGISTRY: Registry[Strategy] = Registry("transition strategy")


def register_strategy(cls: type[Strategy]) -> type[Strategy]:
    """Class decorator: register one instance of ``cls`` under ``cls.name`` (a name taken by
    another strategy is a ``ValueError`` naming both classes)."""
    taken = STRATEGY_REGISTRY.get(cls.name)
    if taken is not None and type(taken) is cls:
        return cls  # the same class again (its module imported twice)
    STRATEGY_REGISTRY.register(cls.name, cls())
    return cls


def strategy(name: str) -> Strategy:
    """The registered strategy ``name`` (a ValueError that lists the registered ones)."""
    found = STRATEGY_REGISTRY.get(name)
    if found is None:
        raise ValueError(f"unknown strategy {name!r}; choose one of {list(STRATEGY_REGISTRY)}")
    return found


__all__ = ["NotApplicable", "StackFacts", "Strategy", "StrategyTick", "STRATEGY_REGISTRY",
           "register_strategy", "strategy"]
