"""The time laws of the reference trajectories, in plain Python: the minimum-jerk scaling and
the ellipse's phase. :mod:`hqp_bench.trajectory` samples its trajectories with them, and the
row kernel (:mod:`.rows`) compiles the very same functions, so that both give the same values
to the bit (``tests/test_trajectory*.py``, ``tests/transition/test_program_rows.py``). Written for
the kernel: only operations numba compiles as Python computes them (no ``**``).
"""

from __future__ import annotations

import math

__all__ = ["quintic_scaling", "ellipse_phase"]


def quintic_scaling(t: float, t0: float, duration: float) -> tuple[float, float, float]:
    """Minimum-jerk time scaling s(t) in [0, 1] with ṡ and s̈ (zero velocity/acceleration at ends)."""
    if duration <= 0.0:
        return (1.0, 0.0, 0.0) if t >= t0 else (0.0, 0.0, 0.0)
    u = (t - t0) / duration
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    # powers as products: the row kernel (hqp_bench.kernels.task_rows) compiles this function,
    # where ``x ** 2`` would be a product but in Python the C library's pow
    w = 1.0 - u
    s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    sd = 30.0 * u * u * (w * w) / duration
    sdd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u) / (duration * duration)
    return s, sd, sdd


def ellipse_phase(tau: float, ramp: float, period: float, s: float,
                  sd: float) -> tuple[float, float, float]:
    """The phase θ, θ̇, θ̈ of an :class:`Ellipse` at ``tau`` seconds after its start: θ̇ rises
    from rest to ``ω = 2π/period`` along the minimum-jerk profile, ``θ̇ = ω s(τ/ramp)``, over
    ``ramp`` seconds; ``s``, ``sd`` are ``quintic_scaling(tau, 0, ramp)``'s s and ṡ (so that
    the compiled row assembly, which compiles this function, needs nothing else)."""
    w = 2.0 * math.pi / period
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if ramp <= 0.0 or tau >= ramp:
        # integral of the ramp: ω·ramp/2, then constant speed
        th0 = w * ramp / 2.0 if ramp > 0.0 else 0.0
        return th0 + w * (tau - max(ramp, 0.0)), w, 0.0
    # θ = ω ∫ s = ω ramp (2.5 u⁴ - 3 u⁵ + u⁶), as products (see quintic_scaling)
    u = tau / ramp
    u2 = u * u
    return w * (ramp * (u2 * u2) * (2.5 - 3.0 * u + u2)), w * s, w * sd
