"""Strict hierarchical quadratic programming (HQP), the cascade of Kim et al. eqs. (5) and (8):
:class:`HierarchicalQP`, the one solver object the rest of the package holds.

A hierarchy is a list of :class:`Level` objects, highest priority first; each level is a set
of rows ``lower <= A x <= upper`` (``lower == upper`` an equality, ``±inf`` a one-sided row).
Level k minimises ``||w_k||²`` subject to ``lower_k <= A_k x + w_k <= upper_k`` while every
higher level keeps its optimal slack, and the optional ``hard`` rows hold in every QP; among
all lexicographic optima the minimum-norm ``x`` is returned. How: :mod:`hqp_bench.qp.reference`.

A solve is one :class:`~hqp_bench.qp.problem.HQPProblem` given to a
:class:`~hqp_bench.qp.cores.FallbackChain` of cores (:data:`~hqp_bench.qp.cores.HQP_CORES`,
registered here): ``core="compiled"`` (the default) tries the numba kernel first
(:mod:`hqp_bench.qp.compiled`) and hands what it cannot settle to the numpy reference
(:mod:`hqp_bench.qp.reference`), which sends a level its active-set step cannot settle to the
QP backends. :meth:`HierarchicalQP.begin` / :meth:`~HierarchicalQP.push` /
:meth:`~HierarchicalQP.finish` are the reference core's, for callers that grow cascades level
by level (the transition solver, the priority measure, the merged strategies).

Re-exports the problem types (``from hqp_bench.qp.hqp import HierarchicalQP, Level, ...``).
"""

from __future__ import annotations

import numpy as np

from hqp_bench.kernels.build import CORES  # noqa: F401 (re-exported)
from hqp_bench.qp.backends import QPBackend
from hqp_bench.qp.compiled import CompiledCore, kernel_header
from hqp_bench.qp.cores import HQP_CORES, FallbackChain, SolverSettings
from hqp_bench.qp.prepared import PreparedProblem
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping
from hqp_bench.qp.problem import HQPProblem, HQPSolution, HQPStatus, Level  # noqa: F401
from hqp_bench.qp.reference import CascadeState, ReferenceCore  # noqa: F401 (re-exported)

HQP_CORES.register("compiled", CompiledCore)
HQP_CORES.register("reference", ReferenceCore)


class HierarchicalQP:
    """Strict lexicographic solver for a list of :class:`Level` (eqs. 5 and 8).

    Keep one instance per cascade that is solved every tick: the backend keeps one warm QP
    object per level slot and problem shape, the compiled core the kernel's tables of the last
    few structures (:class:`~hqp_bench.qp.compiled.CascadeTables`). ``core`` names the first core of its
    :class:`~hqp_bench.qp.cores.FallbackChain` (:data:`~hqp_bench.qp.cores.HQP_CORES`); the
    chain always ends with the reference core, which answers every problem.
    """

    def __init__(
        self,
        n: int,
        warm_start: bool = True,
        backend: str | QPBackend = "proxsuite",
        rank_tol: float = 1e-9,
        feas_tol: float = 1e-7,
        eps_reg: float = 1e-9,
        polish: bool = True,
        fallback: str | QPBackend | None = "quadprog",
        core: str = "compiled",
    ) -> None:
        if n <= 0:
            raise ValueError(f"HierarchicalQP: n must be positive, got {n}")
        if core not in HQP_CORES:
            raise ValueError(f"unknown HQP core {core!r}; choose one of {list(HQP_CORES)}")
        self.n = int(n)
        self.core = core
        self.settings = SolverSettings(warm_start, backend, rank_tol, feas_tol, eps_reg, polish,
                                       fallback)
        self.reference = ReferenceCore(self.n, self.settings)
        first = self.reference if core == ReferenceCore.name else HQP_CORES[core](n, self.settings)
        self.chain = FallbackChain((first,) if first is self.reference else (first, self.reference))
        # the compiled core (loading it raises CoreUnavailable with the cause), else None:
        # its kernel and workspace also run the controller's tick programs
        self.compiled = first if isinstance(first, CompiledCore) else None
        self._kernel = None if self.compiled is None else self.compiled.kernel
        self.workspace = None if self.compiled is None else self.compiled.workspace

    # ------------------------------------------------------------------ public
    def solve(self, levels: list[Level], hard: Level | None = None, slot: str = "") -> HQPSolution:
        """Solve the cascade, highest priority first; ``hard`` holds in every QP.

        ``slot`` names the cascade for warm starting: cascades solved every tick under the same
        slot reuse each other's QP objects level by level.
        """
        first = self.compiled
        if first is None:
            return self.chain.solve(HQPProblem(levels, hard), slot)
        # the chain compiled -> reference, without its loop and, unless the compiled core
        # declines, without the HQPProblem (together 0.6 µs of a 12 µs solve)
        levels = tuple(levels)
        sol = first.solve_levels(levels, hard)
        if sol is not None:
            return sol
        self.chain.handed_over += 1
        return self.reference.solve(HQPProblem(levels, hard), slot)

    def prepare(self, levels: list[Level], hard: Level | None = None) -> PreparedProblem:
        """The cascade of ``levels`` under ``hard`` built once for repeated solves: write new
        numbers into the views of ``level(k)`` (or with ``update``) and call ``solve``
        (:class:`~hqp_bench.qp.prepared.PreparedProblem`; the same answers as :meth:`solve`,
        the numbers written straight into the kernel's tables where :meth:`solve` copies them
        from the levels on every call)."""
        return PreparedProblem(self, levels, hard)

    def solve_problem(self, problem: HQPProblem, slot: str = "") -> HQPSolution:
        """:meth:`solve` of a whole :class:`~hqp_bench.qp.problem.HQPProblem` (damping too)."""
        return self.chain.solve(problem, slot)

    def begin(self, hard: Level | None = None, slot: str = "",
              share_factorisations: bool = False, damping: float = 0.0,
              band: float = 0.0) -> CascadeState:
        """:meth:`ReferenceCore.begin <hqp_bench.qp.reference.ReferenceCore.begin>`: the
        state before any level."""
        return self.reference.begin(hard, slot, share_factorisations, damping, band)

    def push(self, state: CascadeState, lvl: Level, slot: str = "") -> CascadeState:
        """:meth:`ReferenceCore.push <hqp_bench.qp.reference.ReferenceCore.push>`: one more
        (lower-priority) level on top of ``state``."""
        return self.reference.push(state, lvl, slot)

    def finish(self, state: CascadeState, slot: str = "") -> CascadeState:
        """:meth:`ReferenceCore.finish <hqp_bench.qp.reference.ReferenceCore.finish>`: the
        minimum-norm point of the lexicographic optimal set."""
        return self.reference.finish(state, slot)

    def kernel_header(self, damping: TransitionDamping = NO_DAMPING,
                      out: np.ndarray | None = None, blend_damping: float = 0.0) -> np.ndarray:
        """The first ``PRM_HEADER`` slots of the kernel's ``prm``: this solver's tolerances,
        the reference cascades' ``damping`` and the ``Λ²`` of the cascades of weight 1
        (``blend_damping``; into ``out`` if given)."""
        return kernel_header(self.settings, damping, out, blend_damping)

    @property
    def n_reference(self) -> int:
        """Cascades (and tick programs) the compiled core handed to the reference core."""
        return self.chain.handed_over

    @n_reference.setter
    def n_reference(self, value: int) -> None:
        self.chain.handed_over = value

    @property
    def n_fallback(self) -> int:
        """Level QPs the fallback backend solved after the main one failed."""
        return self.reference.n_fallback


__all__ = ["CORES", "CascadeState", "HierarchicalQP", "HQPProblem", "HQPSolution", "HQPStatus",
           "Level", "PreparedProblem"]
