"""Damped least squares for the reference cascades of a transition, fading to the exact cascade.

A reference (offset) cascade of weight ``w = 1 - β`` enters a blended level as ``(1 - β) J q̈_ref``
(Kim et al. eq. 11). Where one of its levels ``A Z y = r`` nears a rank loss inside the null
space of the levels above (a singular value ``σ`` of ``B = A Z`` goes to zero), the exact
least-squares step ``y = Σ u·r / σ`` grows without bound, and with the torque rows in play it
ends on a vertex of the (widened) torque box and flips (docs/transitions.md). Such a level is
solved instead as

    min ||B y - r||² + Σ_i λ_i² (v_iᵀ y)²,        λ_i² = Λ² (1 - (σ_i / ε)²)²  for σ_i < ε,

with ``v_i`` the right singular vectors of ``B``, ``ε = band · max(1, σ_max)`` and
``Λ² = λ_max² (1 - w)``: each direction's step becomes ``σ / (σ² + λ²)`` times its residual,
which is bounded by ``1 / (2 λ)`` and continuous in ``B``. Directions with ``σ >= ε`` are not
damped at all, so a cascade away from a rank loss is the exact one, and at ``w = 1`` (the applied
cascade, and each reference at the end of the transition where it is applied) every ``λ_i`` is
zero: the endpoints stay exact. Directions below the rank tolerance are null directions, left to
the lower levels as in the exact cascade.

Only the level's objective changes: the rows pinned for the lower levels are the level's own,
so the null space handed down is the exact one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Defaults (controller.reference_damping in a scenario). Measured on the counterexample of
# issue 36 (docs/transitions.md, "Damping near a rank loss").
LAMBDA_MAX = 0.1  # λ_max: rad/s² of damping per (m/s² or rad/s²) of task residual
BAND = 0.05  # ε / max(1, σ_max): singular values below this fraction are damped


@dataclass(frozen=True)
class ReferenceDamping:
    """The damping of the reference cascades: ``lambda_max`` (λ_max, 0 = exact references) and
    ``band`` (ε relative to ``max(1, σ_max)``)."""

    lambda_max: float = LAMBDA_MAX
    band: float = BAND

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lambda_max) and self.lambda_max >= 0.0):
            raise ValueError(f"reference damping: lambda_max must be >= 0, got {self.lambda_max}")
        if not (np.isfinite(self.band) and 0.0 < self.band < 1.0):
            raise ValueError(f"reference damping: band must be in (0, 1), got {self.band}")

    def strength(self, weight: float) -> float:
        """``Λ² = λ_max² (1 - w)`` for a cascade of weight ``w`` (0 for the applied cascade)."""
        if weight >= 1.0:
            return 0.0
        return self.lambda_max * self.lambda_max * (1.0 - max(weight, 0.0))


NO_DAMPING = ReferenceDamping(lambda_max=0.0)


def damping_squares(sigma: np.ndarray, strength: float, band: float) -> np.ndarray:
    """``λ_i²`` of each singular value ``σ_i`` (the row-space ones, largest first) for
    ``Λ² = strength``: ``Λ² (1 - (σ_i / ε)²)²`` below ``ε = band · max(1, σ_max)``, else 0."""
    if strength <= 0.0 or sigma.size == 0:
        return np.zeros(sigma.size)
    eps = band * max(1.0, float(sigma[0]))
    t = np.minimum(sigma / eps, 1.0)
    return strength * (1.0 - t * t) ** 2


def withheld(sigma: np.ndarray, lam2: np.ndarray) -> float:
    """The largest fraction of an exact least-squares step the damping withholds in one
    direction, ``max_i λ_i² / (σ_i² + λ_i²)`` (0: the exact step)."""
    if lam2.size == 0:
        return 0.0
    return float(np.max(lam2 / (sigma * sigma + lam2)))
