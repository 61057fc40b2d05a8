"""Soft priorities inside one level, shared by the ``jarquin`` ([9]) and ``weighted`` strategies.

Tasks merged into one least-squares level, ``min Σ_i ω_i ||w_i||²`` over their slacks, are one
equality level whose rows and targets are scaled by ``√ω_i``. A task's slack weight follows its
place in the order (``ω = LEVEL_RATIO ** position``) and is ramped in log space from its place
in the old stack to its place in the new one; a task that is only in one of them is ramped
linearly to or from 0 with its β. The torque limits stay hard rows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from hqp_bench.qp.problem import Level
from hqp_bench.transition.strategies.base import StrategyTick

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import CascadeState

#: the slack weight of a merged task relative to the task just above it (soft priority)
LEVEL_RATIO = 1e-3


def ramped_weight(p_old: int | None, p_new: int | None, s: float) -> float:
    """The slack weight at profile value ``s`` of a task at position ``p_old`` of the old order
    and ``p_new`` of the new one (None: not in that stack)."""
    if p_old is not None and p_new is not None:
        return LEVEL_RATIO ** ((1.0 - s) * p_old + s * p_new)
    if p_new is not None:
        return s * LEVEL_RATIO ** p_new
    if p_old is None:
        raise ValueError("a merged task must be in the old or the new stack")
    return (1.0 - s) * LEVEL_RATIO ** p_old


def merged_level(levels: Sequence[Level], weights: Sequence[float], name: str) -> Level:
    """One equality level ``√ω_i A_i x = √ω_i b_i`` of the equality ``levels`` (ω = 0: left out)."""
    rows, targets = [], []
    for lvl, w in zip(levels, weights):
        if lvl.lower is not lvl.upper and not np.array_equal(lvl.lower, lvl.upper):
            raise ValueError(f"task {lvl.name!r} has inequality rows: a merged level takes "
                             "equality tasks only")
        if w > 0.0:
            r = np.sqrt(w)
            rows.append(r * lvl.A)
            targets.append(r * lvl.lower)
    return Level.equality(np.vstack(rows), np.concatenate(targets), name)


def solve_with_merged(tick: StrategyTick, slot: str, above: Sequence[str],
                      merged: Sequence[str], weights: Sequence[float],
                      below: Sequence[str]) -> "CascadeState":
    """The cascade ``above`` (strict levels), the ``merged`` tasks as one weighted level, then
    ``below`` (strict), under the hard rows; the minimum-norm lexicographic optimum."""
    hqp = tick.hqp
    state = hqp.begin(tick.hard, slot)
    for name in above:
        state = hqp.push(state, tick.level(name), slot)
    lvl = merged_level([tick.level(n) for n in merged], weights, "+".join(merged))
    state = hqp.push(state, lvl, slot)
    for name in below:
        state = hqp.push(state, tick.level(name), slot)
    return hqp.finish(state, slot)


def position(stack: Sequence[str], name: str) -> int | None:
    """The index of ``name`` in ``stack`` (None: absent)."""
    return stack.index(name) if name in stack else None


__all__ = ["LEVEL_RATIO", "merged_level", "position", "ramped_weight", "solve_with_merged"]
