"""The activations β of a tick's cascades, by name: :class:`Beta` references and the two
sources that the spec builders of :mod:`hqp_bench.transition.specs` read them through.

A spec builder names each β it needs: ``S`` (an arriving task), ``ONE_MINUS_S`` (a departing
one), ``avoidance_beta(i)`` (avoidance row i), ``split_beta(j)`` (the j-th singular split),
``ONE`` (a split task's kept rows). It asks its source two things: what an entry holds for
that β (:meth:`BetaValues.beta`), and whether the β is full (1: the entry keeps its own bounds)
or off (0: a split task keeps only its kept rows), which decides the cascade's structure.

* :class:`BetaValues`, the tick's numbers: an entry holds the value (a float), and full/off
  compare it with 1 and 0. The spec of one tick, solved by
  :class:`~hqp_bench.transition.solver.CascadeSolver`.
* :class:`BetaSlots`, a tick program's structure: an entry holds the :class:`Beta` itself, which
  :class:`~hqp_bench.transition.program.TickProgram` maps to its slot of the kernel's ``prm``
  array (the controller writes the values there each tick); full/off are what the program's
  structure key fixes. The specs of every tick of that structure.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import lru_cache


class BetaKind(Enum):
    ONE = "1"
    ZERO = "0"
    S = "s"
    ONE_MINUS_S = "1 - s"
    AVOIDANCE = "avoidance row"
    SPLIT = "singular split"


@dataclass(frozen=True)
class Beta:
    """One β a cascade spec refers to: ``kind`` and, for an avoidance row or a singular split,
    its ``index`` (the row's place in the tick's avoidance rows, the split's in the tick's
    splits)."""

    kind: BetaKind
    index: int = 0

    def __repr__(self) -> str:
        if self.kind in (BetaKind.AVOIDANCE, BetaKind.SPLIT):
            return f"β[{self.kind.value} {self.index}]"
        return f"β[{self.kind.value}]"


ONE = Beta(BetaKind.ONE)
ZERO = Beta(BetaKind.ZERO)  # a program's 1 - s at s = 1 (BetaSlots.end)
S = Beta(BetaKind.S)
ONE_MINUS_S = Beta(BetaKind.ONE_MINUS_S)


@lru_cache(maxsize=256)
def avoidance_beta(i: int) -> Beta:
    """The β of avoidance row ``i``."""
    return Beta(BetaKind.AVOIDANCE, i)


@lru_cache(maxsize=256)
def split_beta(j: int) -> Beta:
    """The β of the tick's ``j``-th singular split."""
    return Beta(BetaKind.SPLIT, j)


@dataclass(frozen=True)
class BetaValues:
    """The tick's β values: the profile value ``s``, the avoidance rows' β and the singular
    splits' β (in the order of ``avoidance_beta(i)`` and ``split_beta(j)``). An entry holds
    the value (``1 - s``: ``1.0 - s``)."""

    s: float
    avoidance: tuple[float, ...] = ()
    split: tuple[float, ...] = ()

    def beta(self, ref: Beta) -> float:
        kind = ref.kind
        if kind is BetaKind.S:
            return self.s
        if kind is BetaKind.ONE_MINUS_S:
            return 1.0 - self.s
        if kind is BetaKind.AVOIDANCE:
            return self.avoidance[ref.index]
        if kind is BetaKind.SPLIT:
            return self.split[ref.index]
        return 0.0 if kind is BetaKind.ZERO else 1.0

    def full(self, ref: Beta) -> bool:
        return self.beta(ref) >= 1.0

    def off(self, ref: Beta) -> bool:
        return self.beta(ref) <= 0.0


@dataclass(frozen=True)
class BetaSlots:
    """The β of a tick program's structure: an entry holds the :class:`Beta` itself.

    What the structure fixes: ``start``, 1 - s rounds to 1 (a transition's first ticks: the
    departing tasks keep their own bounds, the arriving ones are blended with β = s);
    ``end``, s = 1 (the arriving tasks keep their own bounds, the departing ones are blended
    with the constant ``ZERO``; the controller's structure key does not tell s = 1 apart and
    never sets it, a caller that solves the tick at s = 1 as a program does);
    ``avoidance_full``, every avoidance row has β = 1 (the level keeps its own bounds);
    ``split_off[j]``, split j has β = 0 (only its kept rows)."""

    start: bool = False
    end: bool = False
    avoidance_full: bool = False
    split_off: tuple[bool, ...] = ()

    def beta(self, ref: Beta) -> Beta:
        return ZERO if self.end and ref.kind is BetaKind.ONE_MINUS_S else ref

    def full(self, ref: Beta) -> bool:
        kind = ref.kind
        if kind is BetaKind.S:
            return self.end
        if kind is BetaKind.ONE_MINUS_S:
            return self.start
        if kind is BetaKind.AVOIDANCE:
            return self.avoidance_full
        return kind is BetaKind.ONE

    def off(self, ref: Beta) -> bool:
        return ref.kind is BetaKind.SPLIT and self.split_off[ref.index]


BetaSource = BetaValues | BetaSlots

__all__ = ["Beta", "BetaKind", "BetaSlots", "BetaSource", "BetaValues", "ONE", "ONE_MINUS_S", "S",
           "ZERO", "avoidance_beta", "split_beta"]
