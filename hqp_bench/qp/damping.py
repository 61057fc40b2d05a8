"""Damped least squares in a transition's cascades near a rank loss, fading to the exact ones.

A level ``A Z y = r`` of a cascade solved in the null space ``Z`` of the levels above nears a
rank loss where a singular value ``σ`` of ``B = A Z`` goes to zero: the exact least-squares step
``y = Σ u·r / σ`` grows without bound and, with the torque rows in play, ends on a vertex of the
torque box and flips (docs/transitions.md, "Damping near a rank loss"). During a transition
such a level is solved instead as

    min ||B y - r||² + Σ_i λ_i² (v_iᵀ y)²,        λ_i² = Λ² (1 - (σ_i / ε)²)²  for σ_i < ε,

with ``v_i`` the right singular vectors of ``B`` and ``ε = band · max(1, σ_max)``: each
direction's step becomes ``σ / (σ² + λ²)`` times its residual, which is bounded by
``1 / (2 λ)`` and continuous in ``B``. Directions with ``σ >= ε`` are not damped at all, so a
cascade away from a rank loss is the exact one. Directions below the rank tolerance are null
directions, left to the lower levels as in the exact cascade. Only the level's objective
changes: the rows pinned for the lower levels are the level's own, so the null space handed
down is the exact one.

``Λ²`` fades so that both ends of a transition are exact:

* a *reference* (offset) cascade of weight ``w = 1 - β`` (Kim et al. eq. 11): ``Λ² = λ_max²
  (1 - w)``, none at ``w = 1``, where it is the applied old or new stack;
* the *blended* cascade at profile value ``s``: ``Λ² = λ_max² · 4 s (1 - s)``, none at ``s = 0``
  (the old stack) and ``s = 1`` (the new one), at most ``λ_max²`` halfway.

Outside a transition nothing is damped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Defaults (controller.transition_damping in a scenario). Measured on the counterexamples of
# issue 36 (docs/transitions.md, "Damping near a rank loss").
LAMBDA_MAX = 0.1  # λ_max: rad/s² of damping per (m/s² or rad/s²) of task residual
BAND = 0.05  # ε / max(1, σ_max): singular values below this fraction are damped


@dataclass(frozen=True)
class TransitionDamping:
    """The damping of a transition's cascades: ``lambda_max`` (λ_max, 0 = exact cascades) and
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

    def blend_strength(self, s: float) -> float:
        """``Λ² = λ_max² · 4 s (1 - s)`` for the blended cascade at profile value ``s``."""
        if not 0.0 < s < 1.0:
            return 0.0
        return self.lambda_max * self.lambda_max * 4.0 * s * (1.0 - s)


NO_DAMPING = TransitionDamping(lambda_max=0.0)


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
