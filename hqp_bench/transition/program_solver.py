"""Cascade specs solved by the compiled core the way the controller solves them: through a
:class:`~hqp_bench.transition.program.TickProgram` (every cascade of a tick in one kernel
call), made once per structure, falling back to
:class:`~hqp_bench.transition.solver.CascadeSolver` (the reference core) on a tick the program
does not settle. For callers outside the controller: the scaling bench and the tests that
hold the compiled core's cascades against the reference core's.

The specs come from ``roots_of(betas)``, a function of the tick's β source
(:mod:`hqp_bench.transition.betas`; the controller's ``_specs``): called with the structure's
``BetaSlots`` to make the program (at s = 1 ``BetaSlots(end=True)``), with the tick's
``BetaValues`` for the fallback. Entries are plain or transition-blended (β = s or 1 - s); avoidance
rows and singular splits are the controller's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from hqp_bench.kernels.codes import (BAD_ROWS, META_FIRST_LEVEL, META_FIRST_ROW, META_LEVELS,
                                     META_ROWS, PRM_BLEND_DAMPING, PRM_HEADER, SOLVED)
from hqp_bench.qp.damping import TransitionDamping
from hqp_bench.qp.hqp import CascadeState, HierarchicalQP, HQPStatus, Level
from hqp_bench.transition.betas import BetaSlots, BetaSource, BetaValues
from hqp_bench.transition.program import ONE_MINUS_S_SLOT, S_SLOT, TickProgram, block_key
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import Spec

__all__ = ["ProgramSolver", "ProgramState", "SolvedTick"]

RootsOf = Callable[[BetaSource], Sequence[Spec]]


class ProgramState:
    """One root cascade as the tick program solved it (what the tests read of a
    :class:`~hqp_bench.qp.hqp.CascadeState`): ``x``, status, the freedom entering each level,
    and each level as solved (its bounds blended where the kernel blended them) with its
    slack. Copied out of the program's buffers, which the next tick overwrites."""

    __slots__ = ("x", "freedom", "withheld", "_A", "_names", "_lo", "_hi", "_starts")
    status = HQPStatus.SOLVED
    ok = True
    failed_level = None
    message = ""
    n_backend = 0

    def __init__(self, prog: TickProgram, root: int, levels: Callable[[str], Level]) -> None:
        c = int(prog.roots[root])
        meta = prog.meta[c]
        r0, cm = meta[META_FIRST_ROW], meta[META_ROWS]
        l0, L = meta[META_FIRST_LEVEL], meta[META_LEVELS]
        self.x = prog.xs[c].copy()
        self.freedom = prog.lv[2, l0:l0 + L].tolist()
        self.withheld = float(prog.tq[2, 1])  # the call's (every cascade of the tick)
        self._starts = prog.lv[0, l0:l0 + L + 1].tolist()
        self._lo, self._hi = prog.fb[3, r0:r0 + cm].copy(), prog.fb[4, r0:r0 + cm].copy()
        self._names = [e.task for e in prog.specs[c]]
        self._A = [levels(name).A for name in self._names]

    @property
    def names(self) -> list[str]:
        return list(self._names)

    @property
    def levels(self) -> list[Level]:
        """The levels as solved (blended bounds where the kernel blended them)."""
        st = self._starts
        return [Level.trusted(A, self._lo[st[i]:st[i + 1]], self._hi[st[i]:st[i + 1]], name)
                for i, (A, name) in enumerate(zip(self._A, self._names))]

    @property
    def slacks(self) -> list[np.ndarray]:
        return [lvl.slack(self.x) for lvl in self.levels]


@dataclass
class SolvedTick:
    """The roots of one :meth:`ProgramSolver.solve`: their states (in ``roots_of``'s order),
    the level solves and backend QPs of the tick, and whether the tick program settled it
    (False: :class:`~hqp_bench.transition.solver.CascadeSolver` and the reference core did)."""

    states: list[ProgramState | CascadeState]
    n_qp: int
    n_backend_qp: int
    by_program: bool


class ProgramSolver:
    """Solves the cascade specs of a tick by the compiled core of ``hqp`` (see the module
    docstring); one tick program per structure (the BetaSlots specs), kept across ticks.
    ``levels(task)`` is the task's (unblended) level, ``hard`` the hard rows (both may be
    replaced between ticks, with the same shapes: a program keeps its row counts);
    ``damping``: the reference cascades', ``blend_damping``: the ``Λ²`` of the cascades of
    weight 1."""

    def __init__(self, hqp: HierarchicalQP, hard: Level | None, levels: Callable[[str], Level],
                 damping: TransitionDamping = TransitionDamping(),
                 blend_damping: float = 0.0) -> None:
        if hqp.compiled is None:
            raise ValueError(f"ProgramSolver runs the compiled core; this solver's core is "
                             f"{hqp.core!r} (use CascadeSolver)")
        self.hqp, self.hard, self.levels = hqp, hard, levels
        self.damping, self.blend_damping = damping, blend_damping
        self._programs: dict[tuple, TickProgram] = {}

    def solve(self, roots_of: RootsOf, s: float = 1.0) -> SolvedTick:
        """The roots ``roots_of(betas)`` at profile value ``s``: in one call of the tick
        program, or, when it does not settle them, by :class:`CascadeSolver` (the reference
        core)."""
        # the β of the program's structure: the controller's (1 - s rounds to 1: the departing
        # tasks are plain entries); at s = 1 the end's (the arriving tasks are plain entries,
        # which the controller meets as the new stack; the departing ones blended with 0)
        values = BetaValues(s)
        roots = tuple(roots_of(BetaSlots(start=1.0 - s >= 1.0, end=s >= 1.0)))
        prog = self._programs.get(roots)
        if prog is None:
            prog = self._programs[roots] = self._program(roots)
        levels, hqp = self.levels, self.hqp
        for _, name, A, lo, hi in prog.views:
            lvl = levels(name)
            A[:], lo[:], hi[:] = lvl.A, lvl.lower, lvl.upper
        if self.hard is not None:
            A, lo, hi = prog.hard
            A[:], lo[:], hi[:] = self.hard.A, self.hard.lower, self.hard.upper
        prm = prog.prm
        prm[S_SLOT], prm[ONE_MINUS_S_SLOT] = s, 1.0 - s
        prm[PRM_BLEND_DAMPING] = self.blend_damping
        status = prog.run(hqp._kernel, hqp.workspace)
        if status == SOLVED:
            states = [ProgramState(prog, i, levels) for i in range(len(roots))]
            return SolvedTick(states, prog.n_qp, 0, True)
        if status != BAD_ROWS:  # the kernel hands the tick to the reference core
            hqp.n_reference += 1
        cs = CascadeSolver(hqp, self.hard, lambda e: levels(e.task), damping=self.damping,
                           blend_damping=self.blend_damping)
        states = [cs.solve(root, f"root{i}") for i, root in enumerate(roots_of(values))]
        return SolvedTick(states, cs.n_qp, cs.n_backend_qp, False)

    def _program(self, roots: tuple[Spec, ...]) -> TickProgram:
        blocks: dict[tuple[str, str], int] = {}

        def visit(spec: Spec) -> None:
            for e in spec:
                if e.rows:
                    raise ValueError(f"{e.task}: ProgramSolver solves plain and blended "
                                     f"entries, not a singular split's rows ({e.rows!r})")
                key = block_key(e, "")
                if key not in blocks:
                    blocks[key] = self.levels(e.task).m
                if e.offset is not None:
                    visit(e.offset)

        for root in roots:
            visit(root)
        hqp = self.hqp
        mh = 0 if self.hard is None else self.hard.m
        prog = TickProgram(roots, blocks, {}, hqp.n, mh, "", 0, 0)
        hqp.kernel_header(self.damping, prog.prm[:PRM_HEADER])
        return prog
