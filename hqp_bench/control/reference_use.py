"""How far a controller's transition references went beyond the torque limits."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ReferenceUse:
    """How far the reference (offset) cascades of the continuous transitions went beyond the
    torque limits (docs/transitions.md, "Torque limits in the reference cascades").

    A reference cascade of weight ``w = 1 - β`` is solved with the limits widened by ``1 / w``.
    Where its solution's torque stays within the real limits (excess ≤ 1) it *is* the old or new
    stack of the paper with the limits as hard rows; where it exceeds them, the blended rows are
    pulled towards a reference the arm could not execute on its own (its weighted contribution
    ``(1 - β) τ_ref`` still within the limits). ``excess`` of a tick is the largest
    ``|τ_ref,i| / τ_max,i`` over its reference cascades.
    """

    transition_ticks: int = 0  # ticks that solved at least one reference cascade
    ticks_beyond: int = 0  # of those, ticks with an excess above 1
    max_excess: float = 0.0
    t_max_excess: float = float("nan")

    def add(self, t: float, excess: float) -> None:
        self.transition_ticks += 1
        if excess > 1.0:
            self.ticks_beyond += 1
        if excess > self.max_excess:
            self.max_excess, self.t_max_excess = excess, t


__all__ = ["ReferenceUse"]
