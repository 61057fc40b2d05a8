"""The compiled core: the cascade of one :class:`~hqp_bench.qp.problem.HQPProblem` in one
call of the numba kernel (:mod:`hqp_bench.kernels`: a one-cascade program of ``run_program``),
declining (None) a cascade with a level the kernel cannot settle; and the kernel's header
(tolerances, damping) that the tick programs of :mod:`hqp_bench.transition.program` share.

Loading the kernel raises :class:`~hqp_bench.kernels.build.CoreUnavailable` with the cause
when numba is missing or the kernel does not build.
"""

from __future__ import annotations

import numpy as np

from hqp_bench.kernels.build import load as load_kernel
from hqp_bench.kernels.codes import (PRM_BAND, PRM_BLEND_DAMPING, PRM_DAMPING, PRM_FEAS_TOL,
                                     PRM_HEADER, PRM_RANK_TOL, PRM_RELAX_TOL, SOLVED)
from hqp_bench.kernels.workspace import Cascade, Workspace, hard_rows, no_hard_rows, stack
from hqp_bench.qp.cores import SolverSettings
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level

__all__ = ["CompiledCore", "kernel_header"]


def kernel_header(settings: SolverSettings, damping: TransitionDamping = NO_DAMPING,
                  out: np.ndarray | None = None, blend_damping: float = 0.0,
                  band: float | None = None) -> np.ndarray:
    """The first ``PRM_HEADER`` slots of the kernel's ``prm``: the tolerances of
    ``settings``, the reference cascades' ``damping`` (its ``band`` unless ``band`` is given)
    and the ``Λ²`` of the cascades of weight 1 (``blend_damping``); into ``out`` if given."""
    prm = np.empty(PRM_HEADER) if out is None else out
    prm[PRM_RANK_TOL] = settings.rank_tol
    prm[PRM_FEAS_TOL] = settings.feas_tol
    prm[PRM_RELAX_TOL] = settings.relax_tol
    prm[PRM_DAMPING] = damping.lambda_max * damping.lambda_max
    prm[PRM_BAND] = damping.band if band is None else band
    prm[PRM_BLEND_DAMPING] = blend_damping
    return prm


class CompiledCore:
    """The numba kernel as a :class:`~hqp_bench.qp.cores.Core`: ``kernel`` (the loaded module),
    ``workspace`` (its snapshot buffers and scratch arenas, shared with the tick programs run
    through the same solver)."""

    name = "compiled"

    def __init__(self, n: int, settings: SolverSettings = SolverSettings()) -> None:
        self.n = int(n)
        self.settings = settings
        self.kernel = load_kernel()
        self.workspace = Workspace(self.n)
        self._prm = np.zeros(PRM_HEADER)

    def solve(self, problem: HQPProblem, slot: str = "") -> HQPSolution | None:
        """The cascade in one kernel call; None when the kernel does not settle it (the next
        core solves it, with the QP backend for the level in question). Its damping: that of
        a cascade of weight 1 (``Λ²`` = ``problem.damping``)."""
        problem.check_columns(self.n)
        levels = problem.levels
        c = stack(levels, self.hard_block(problem.hard), self.n)
        info = self.run(c, blend_damping=problem.damping, band=problem.band)
        if info[0] != SOLVED:
            return None
        x = c.x.copy()
        return HQPSolution(x=x, slacks=[lvl.slack(x) for lvl in levels], n_qp=int(info[2]),
                           status=HQPStatus.SOLVED, freedom=c.freedom.tolist(),
                           withheld=float(c.tq[2, 1]))

    def run(self, c: Cascade, blend_damping: float = 0.0, band: float | None = None) -> np.ndarray:
        """One kernel call on the stacked cascade ``c`` (a cascade of weight 1, from its hard
        rows; damped by ``Λ² = blend_damping``); returns its info array (status, level, level
        solves)."""
        prm = kernel_header(self.settings, NO_DAMPING, self._prm, blend_damping, band)
        return self.workspace.run(self.kernel, c, prm)

    def hard_block(self, hard: Level | None) -> tuple[np.ndarray, np.ndarray]:
        """The hard rows as the kernel reads them (``[A | lower | upper]``)."""
        if hard is None:
            return no_hard_rows(self.n)
        return hard_rows(hard.A, hard.lower, hard.upper)
