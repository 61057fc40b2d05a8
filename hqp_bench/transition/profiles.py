"""Activation profiles β(t) (Kim et al., Section III): the cubic smoothstep (the authors'
choice) and a tanh sigmoid (the paper names both), monotone, C¹, exactly 0 before and 1 after
the transition; the one smoothstep of the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable


def smoothstep(s: float) -> float:
    """Cubic smoothstep 3s² - 2s³ on s clamped to [0, 1] (C¹, zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def tanh_sigmoid(s: float, steepness: float = 1.0) -> float:
    """A hyperbolic-tangent sigmoid that is exactly 0 at s <= 0 and 1 at s >= 1.

    ``½ (1 + tanh(k (s - ½) / (s (1 - s))))``: the argument runs from -∞ to +∞ over (0, 1)
    and its derivative ``((s - ½)² + ¼) / (s (1 - s))²`` is positive, so the profile is
    monotone, and every derivative vanishes at both ends (C^∞, flatter ends than smoothstep).
    """
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    arg = steepness * (s - 0.5) / (s * (1.0 - s))
    return 0.5 * (1.0 + math.tanh(arg))


PROFILES: dict[str, Callable[[float], float]] = {"smoothstep": smoothstep, "tanh": tanh_sigmoid}


@dataclass(frozen=True)
class Activation:
    """β(t) rising from 0 at ``start`` to 1 at ``start + duration`` along a named profile."""

    start: float
    duration: float
    profile: str = "smoothstep"

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"unknown activation profile {self.profile!r}; "
                             f"choose one of {sorted(PROFILES)}")
        if not (math.isfinite(self.start) and math.isfinite(self.duration)) or self.duration < 0:
            raise ValueError(f"activation needs a finite start and a duration >= 0, "
                             f"got start={self.start}, duration={self.duration}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    def __call__(self, t: float) -> float:
        if self.duration == 0.0:
            return 1.0 if t >= self.start else 0.0
        return PROFILES[self.profile]((t - self.start) / self.duration)


__all__ = ["smoothstep", "tanh_sigmoid", "PROFILES", "Activation"]
