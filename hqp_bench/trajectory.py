"""Reference trajectories: position, velocity and acceleration at time t.

All trajectories are offsets from an origin fixed when the task starts (the measured pose or
configuration at that instant), so a scenario says "move -20 cm in y" rather than where the
arm happens to be. Every profile starts and ends at rest with zero acceleration (C² in time),
so the feed-forward terms of the PD tasks never jump.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def quintic_scaling(t: float, t0: float, duration: float) -> tuple[float, float, float]:
    """Minimum-jerk time scaling s(t) in [0, 1] with ṡ and s̈ (zero velocity/acceleration at ends)."""
    if duration <= 0.0:
        return (1.0, 0.0, 0.0) if t >= t0 else (0.0, 0.0, 0.0)
    u = (t - t0) / duration
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    sd = 30.0 * u * u * (1.0 - u) ** 2 / duration
    sdd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u) / duration**2
    return s, sd, sdd


class Trajectory:
    """An offset trajectory of dimension ``dim``: ``sample(t) -> (offset, velocity, acceleration)``."""

    dim: int

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


@dataclass
class Hold(Trajectory):
    """Stay at the origin."""

    dim: int

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(self.dim)
        return z, z.copy(), z.copy()


@dataclass
class Quintic(Trajectory):
    """Straight line from the origin to ``offset`` with a minimum-jerk profile over [t0, t0+duration]."""

    offset: np.ndarray
    t0: float
    duration: float

    def __post_init__(self) -> None:
        self.offset = np.asarray(self.offset, dtype=float)
        self.dim = self.offset.size

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = quintic_scaling(t, self.t0, self.duration)
        return self.offset * s, self.offset * sd, self.offset * sdd


@dataclass
class Ellipse(Trajectory):
    """An ellipse through the origin in the plane spanned by unit vectors ``u`` and ``v``.

    offset(θ) = a (cos θ - 1) u + b sin θ v, so θ = 0 is the start point. The phase θ(t)
    accelerates smoothly (minimum-jerk) from rest to ``2π/period`` over ``ramp`` seconds, so
    the reference starts at rest.
    """

    a: float
    b: float
    u: np.ndarray
    v: np.ndarray
    period: float
    t0: float = 0.0
    ramp: float = 1.0

    def __post_init__(self) -> None:
        self.u = np.asarray(self.u, dtype=float)
        self.v = np.asarray(self.v, dtype=float)
        self.dim = self.u.size

    def _phase(self, t: float) -> tuple[float, float, float]:
        w = 2.0 * np.pi / self.period
        tau = t - self.t0
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if self.ramp <= 0.0 or tau >= self.ramp:
            # integral of the ramp: ω·ramp/2, then constant speed
            th0 = w * self.ramp / 2.0 if self.ramp > 0 else 0.0
            return th0 + w * (tau - max(self.ramp, 0.0)), w, 0.0
        # θ̇ = ω s(τ/ramp) with s the minimum-jerk scaling; θ is its integral.
        u = tau / self.ramp
        s, sd, _ = quintic_scaling(tau, 0.0, self.ramp)
        integral = self.ramp * (2.5 * u**4 - 3 * u**5 + u**6)
        return w * integral, w * s, w * sd

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th, thd, thdd = self._phase(t)
        c, s = np.cos(th), np.sin(th)
        p = self.a * (c - 1.0) * self.u + self.b * s * self.v
        dp = -self.a * s * self.u + self.b * c * self.v  # d p / d θ
        ddp = -self.a * c * self.u - self.b * s * self.v
        return p, dp * thd, ddp * thd * thd + dp * thdd
