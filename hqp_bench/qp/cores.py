"""The HQP cores behind :class:`~hqp_bench.qp.hqp.HierarchicalQP`: the :class:`Core` protocol,
the registry of cores (:data:`HQP_CORES`), the settings every core is built from, and the
:class:`FallbackChain` that tries cores in turn.

A core solves one :class:`~hqp_bench.qp.problem.HQPProblem` or declines it (None): the
compiled core (:mod:`hqp_bench.qp.compiled`, the numba kernel) declines a cascade with a
level its active-set step cannot settle; the reference core (:mod:`hqp_bench.qp.reference`,
numpy) answers every problem, sending such a level to the QP backends
(:class:`~hqp_bench.qp.level_qp.BackendChain`). The chain of ``core="compiled"`` is
therefore compiled -> reference -> QP backend, that of ``core="reference"`` reference -> QP
backend. :mod:`hqp_bench.qp.hqp` registers both cores (compiled first, the default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

from hqp_bench.qp.backends import QPBackend
from hqp_bench.qp.problem import HQPProblem, HQPSolution
from hqp_bench.registry import Registry

__all__ = ["Core", "CoreFactory", "FallbackChain", "HQP_CORES", "SolverSettings"]


@dataclass(frozen=True)
class SolverSettings:
    """What a core is built from (:class:`~hqp_bench.qp.hqp.HierarchicalQP`'s arguments):
    whether level QPs are warm-started, the QP backend and its exact fallback (None: none),
    the rank and feasibility tolerances, the backend's Tikhonov term, whether a backend's
    answer is polished exact, and the relative widening of inherited rows in a level's QP."""

    warm_start: bool = True
    backend: str | QPBackend = "proxsuite"
    rank_tol: float = 1e-9
    feas_tol: float = 1e-7
    eps_reg: float = 1e-9
    polish: bool = True
    fallback: str | QPBackend | None = "quadprog"
    relax_tol: float = 1e-9


class Core(Protocol):
    """An implementation of the cascade: the one method every core has."""

    name: str

    def solve(self, problem: HQPProblem, slot: str = "") -> HQPSolution | None:
        """The cascade's solution (a failure as its status), or None when this core cannot
        settle it and the next core of a :class:`FallbackChain` is to solve it. ``slot``
        names the cascade for warm starting across ticks."""
        ...


class CoreFactory(Protocol):
    """What :data:`HQP_CORES` holds: a core class, built as ``cls(n, settings)``."""

    def __call__(self, n: int, settings: SolverSettings) -> Core: ...


#: The HQP cores by name (``HierarchicalQP(core=...)``, ``controller.core``); the names are
#: those of :data:`hqp_bench.kernels.build.CORES` (the schema and the CLI read that tuple
#: without importing a core; a test holds the two equal).
HQP_CORES: Registry[CoreFactory] = Registry("HQP core")


class FallbackChain:
    """Cores tried in order on each problem: the first answer wins. Every core but the last
    may decline (None); the last must answer. ``handed_over`` counts the problems the first
    core passed on (for the compiled core: the cascades it handed to the reference)."""

    def __init__(self, cores: Sequence[Core]) -> None:
        if not cores:
            raise ValueError("a fallback chain needs at least one core")
        self.cores = tuple(cores)
        self.handed_over = 0

    def solve(self, problem: HQPProblem, slot: str = "") -> HQPSolution:
        cores = self.cores
        for i, core in enumerate(cores[:-1]):
            sol = core.solve(problem, slot)
            if sol is not None:
                return sol
            if i == 0:
                self.handed_over += 1
        sol = cores[-1].solve(problem, slot)
        if sol is None:
            raise RuntimeError(f"the last core of a fallback chain ({cores[-1].name}) "
                               f"declined a problem")
        return sol
