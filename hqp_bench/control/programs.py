"""A controller's tick programs (:class:`~hqp_bench.transition.program.TickProgram`): one per
structure of the tick's cascades, made once from the specs and kept (bounded) across ticks."""

from __future__ import annotations

from typing import Callable

import numpy as np

from hqp_bench.control.avoidance_level import AVOID
from hqp_bench.transition.betas import BetaSlots
from hqp_bench.transition.program import AVOID_KEY, TickProgram, block_key

PROGRAMS_KEPT = 64  # structures kept; one seen long ago is made again if met again


def structure_key(stack: tuple[str, ...], running, s: float, group_beta: tuple[float, ...],
                  split: dict[str, tuple[int, int, float]]) -> tuple:
    """What the structure of the tick's cascades depends on (not the β values): ``(stack or
    transition, start, rows, full, splits)`` with ``start`` (1 - s rounds to 1: the departing
    tasks are plain entries), the avoidance rows' count, whether all of them are fully active,
    and per split task (name, kept rows, singular rows, removed); the last three are left out
    when there are neither avoidance rows nor splits."""
    where = stack if running is None else running.key
    start = 1.0 - s >= 1.0
    if not group_beta and not split:
        return where, start
    return (where, start, len(group_beta), all(b >= 1.0 for b in group_beta),
            tuple((name, kept, sing, beta <= 0.0) for name, (kept, sing, beta) in split.items()))


class ProgramCache:
    """The tick programs by structure key (:func:`structure_key`). ``specs(betas, n_group,
    split)`` gives a tick's roots (:func:`~hqp_bench.control.tick_specs.tick_specs` bound to
    the controller), ``task_rows(name)`` a task's row count, ``header(prm)`` writes the kernel
    header (tolerances, damping) into a new program's ``prm``; ``n`` joints, ``hard_rows`` the
    torque-limit rows (0: none)."""

    def __init__(self, specs: Callable, task_rows: Callable[[str], int],
                 header: Callable[[np.ndarray], None], n: int, hard_rows: int) -> None:
        self._specs, self._task_rows, self._header = specs, task_rows, header
        self.n, self.hard_rows = n, hard_rows
        self.programs: dict[tuple, TickProgram] = {}

    def get(self, key: tuple) -> TickProgram:
        """The tick program of the structure ``key``, made on first use."""
        prog = self.programs.get(key)
        return prog if prog is not None else self._make(key)

    def _make(self, key: tuple) -> TickProgram:
        """The specs made once from the key's :class:`BetaSlots` (their entries refer to the
        program's β slots: :mod:`hqp_bench.transition.program`), and the program of them."""
        _, start, *rest = key
        G, full, splits = rest if rest else (0, True, ())
        slots = BetaSlots(start=start, avoidance_full=full,
                          split_off=tuple(removed for *_, removed in splits))
        roots, _ = self._specs(slots, G, {name: (kept, sing) for name, kept, sing, _ in splits})
        blocks: dict[tuple[str, str], int] = {}

        def visit(sp) -> None:
            for e in sp:
                key_ = block_key(e, AVOID)
                if key_ not in blocks:
                    blocks[key_] = G if key_ == AVOID_KEY else self._task_rows(e.task)
                if e.offset is not None:
                    visit(e.offset)

        for root in roots:
            visit(root)
        prog = TickProgram(roots, blocks, {name: kept for name, kept, _, _ in splits}, self.n,
                           self.hard_rows, AVOID, G, len(splits))
        self._header(prog.prm)
        if len(self.programs) >= PROGRAMS_KEPT:
            self.programs.clear()
        self.programs[key] = prog
        return prog


__all__ = ["ProgramCache", "structure_key"]
