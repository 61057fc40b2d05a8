"""The controller's safe fallback: what it commands on a tick it cannot solve."""

from __future__ import annotations

import numpy as np

from hqp_bench.signals.events import Event
from hqp_bench.model.robot import RobotModel


class ControllerFault(RuntimeError):
    """Raised by a controller with ``on_fault="stop"`` when it would fall back."""


class FallbackPolicy:
    """The last good torque decaying into gravity compensation, on every tick that fails.

    ``τ = a τ_good + (1 - a) (g(q) - D q̇)``, ``a = exp(-(t - t_fault) / decay)``, with ``g``
    and the state taken from the measurement when it is finite, else from the last good one;
    clipped to the torque limits; never non-finite. A ``fallback`` event is logged when a fault
    starts and ``recovered`` when a tick solves again. With ``on_fault="stop"`` a
    :class:`ControllerFault` is raised instead (the run ends cleanly).
    """

    def __init__(self, damping: float = 5.0, decay: float = 0.05, on_fault: str = "continue") -> None:
        if on_fault not in ("continue", "stop"):
            raise ValueError(f"on_fault must be 'continue' or 'stop', got {on_fault!r}")
        self.damping = damping  # D, N m s/rad
        self.decay = decay  # s
        self.on_fault = on_fault
        self.last_good: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # q, q̇, τ
        self.since: float | None = None  # when the running fault started

    def good(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             events: list[Event]) -> None:
        """A tick solved: remember its state and torque; end a running fault."""
        if self.since is not None:
            events.append(Event(t, "recovered", f"after {t - self.since:.4f} s"))
            self.since = None
        self.last_good = (q, qd, tau)

    def command(self, robot: RobotModel, t: float, why: str,
                events: list[Event]) -> tuple[np.ndarray, np.ndarray]:
        """The fallback torque of a failed tick and its q̈ (see the class docstring)."""
        if self.since is None:
            self.since = t
            events.append(Event(t, "fallback", why))
            if self.on_fault == "stop":
                raise ControllerFault(f"t={t:.4f} s: {why}")
        q_now, qd_now = robot.q, robot.qd
        if not (np.isfinite(q_now).all() and np.isfinite(qd_now).all()) and self.last_good:
            q_now, qd_now = self.last_good[0], self.last_good[1]
        if not (np.isfinite(q_now).all() and np.isfinite(qd_now).all()):
            q_now, qd_now = np.zeros(robot.n), np.zeros(robot.n)
        robot.update(q_now, np.zeros(robot.n))  # gravity only
        gravity = robot.h.copy()
        robot.update(q_now, qd_now)
        safe = gravity - self.damping * qd_now
        a = float(np.exp(-(t - self.since) / self.decay)) if self.decay > 0 else 0.0
        tau = safe if self.last_good is None else a * self.last_good[2] + (1.0 - a) * safe
        tau = np.clip(np.nan_to_num(tau, nan=0.0, posinf=0.0, neginf=0.0),
                      -robot.limits.tau_max, robot.limits.tau_max)
        qdd = np.linalg.solve(robot.M, tau - robot.h)
        return tau, qdd


__all__ = ["ControllerFault", "FallbackPolicy"]
