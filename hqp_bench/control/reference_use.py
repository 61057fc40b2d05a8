"""How far a controller's transition references went beyond the torque limits, and how much
the damping near a rank loss withheld."""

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

    Near a rank loss the levels of a transition's cascades, references and the blended one, are
    damped (:mod:`hqp_bench.qp.damping`): ``withheld`` of a tick is the largest fraction
    ``λ² / (σ² + λ²)`` of an exact least-squares step that the damping withheld in one direction
    of one level of one of them (0: every cascade exact).
    """

    transition_ticks: int = 0  # ticks that solved at least one reference cascade
    ticks_beyond: int = 0  # of those, ticks with an excess above 1
    max_excess: float = 0.0
    t_max_excess: float = float("nan")
    damping_ticks: int = 0  # transition ticks seen by add_damping
    ticks_damped: int = 0  # of those, ticks on which the damping withheld part of a step
    max_withheld: float = 0.0
    t_max_withheld: float = float("nan")

    def add(self, t: float, excess: float) -> None:
        """A tick whose reference cascades reached ``excess`` (largest |τ_ref,i| / τ_max,i)."""
        self.transition_ticks += 1
        if excess > 1.0:
            self.ticks_beyond += 1
        if excess > self.max_excess:
            self.max_excess, self.t_max_excess = excess, t

    def add_damping(self, t: float, withheld: float) -> None:
        """A transition tick whose damping withheld ``withheld`` of a step (0: none)."""
        self.damping_ticks += 1
        if withheld > 0.0:
            self.ticks_damped += 1
            if withheld > self.max_withheld:
                self.max_withheld, self.t_max_withheld = withheld, t


__all__ = ["ReferenceUse"]
