"""State-driven avoidance rows (paper Sec. IV): what a joint-limit or obstacle constraint gives.

Avoidance constraints are 1-row inequalities that appear when the robot comes near a limit and
disappear when it moves away. Each tick every avoidance source returns the rows that are
*present* with their activation β in [0, 1]; the controller stacks them into one level at the
top of the stack and blends every row with eq. 11 against the solution of the stack without
that level. A row is present from the moment its activation leaves 0 until the state has moved
back past a hysteresis margin, so a row never appears and vanishes on alternate ticks.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hqp_bench.transition import smoothstep

if TYPE_CHECKING:
    from hqp_bench.robot import RobotModel


@dataclass
class AvoidanceRow:
    """``lower <= J q̈ + Jdqd <= upper`` with activation ``beta``; ``key`` names it uniquely."""

    key: str
    J: np.ndarray  # (n,)
    Jdqd: float
    lower: float
    upper: float
    beta: float


class AvoidanceSource(ABC):
    """What the controller's avoidance level asks of a source (joint limits, obstacles).

    ``rows`` returns the rows present at the robot model's state with their activation;
    ``min_distance`` is the smallest distance (m) the source measured on its last ``rows`` call,
    NaN for a source that measures no distance (it then does not count towards the trace's
    ``min_obstacle_distance``).
    """

    name: str
    min_distance: float = float("nan")

    @abstractmethod
    def rows(self, robot: "RobotModel", t: float) -> list[AvoidanceRow]:
        """The present rows (with β) at time ``t``."""


def activation_ramp(u: float) -> float:
    """Smoothstep of the depth ``u`` into an activation buffer (0 at its edge, 1 at the limit)."""
    return smoothstep(u)


class Hysteresis:
    """Present once ``u > 0``; absent again only after ``u < -margin`` (u: depth into the buffer)."""

    def __init__(self, margin: float) -> None:
        self.margin = margin
        self.present: set[str] = set()

    def update(self, key: str, u: float) -> bool:
        if u > 0.0:
            self.present.add(key)
        elif u < -self.margin:
            self.present.discard(key)
        return key in self.present
