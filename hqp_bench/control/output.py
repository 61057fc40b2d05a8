"""One control tick's command and diagnostics: what :meth:`Controller.step` returns.

The run loop's trace copies the fields that the signal registry's entries ``read``
(:mod:`hqp_bench.signals.registry`); a new recorded signal the controller produces is a field
here plus its registry entry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hqp_bench.qp.problem import HQPStatus

__all__ = ["ControlOutput"]


@dataclass(slots=True, kw_only=True)
class ControlOutput:
    """A tick's output, built by name (keyword-only fields)."""

    tau: np.ndarray  # joint torque τ = M q̈ + h [N m] (eq. 8 with τ eliminated)
    qdd: np.ndarray  # the solved joint acceleration q̈ [rad/s²]
    status: HQPStatus
    n_qp: int  # QPs solved this tick
    n_backend_qp: int  # of which solved by the QP backend (not in closed form)
    solve_time: float  # seconds of wall clock spent in step()
    stack: tuple[str, ...]  # structural order, highest priority first
    betas: dict[str, float]  # activation of every task in use this tick
    errors: dict[str, float]  # task-error norm of every task in use this tick
    in_transition: bool
    fallback: bool = False
    message: str = ""
    min_obstacle_distance: float = float("nan")  # m; NaN: no source measures a distance
    avoidance_rows: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED
