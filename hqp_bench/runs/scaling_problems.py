"""The synthetic hierarchies of ``hqp-bench bench --scaling`` (:mod:`hqp_bench.runs.scaling`),
seeded: ``n`` variables, ``L`` task levels of ``ROWS`` Jacobian-like equality rows, an optional
joint-limit-like inequality level on top, torque-limit-like hard rows with margin; and the
swap of task levels 2 and 3 its transition points time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hqp_bench.qp.hqp import HierarchicalQP, Level

ROWS = 6  # rows per task level
VARIANTS = 8  # perturbed copies of a hierarchy, solved in turn (consecutive ticks)
SEED = 18
TRANSITION_BETA = 0.5



@dataclass
class Problem:
    """One synthetic hierarchy: task levels (top first), the optional inequality level on top,
    torque-limit-like hard rows. Arrays only; :meth:`levels` builds the Level objects."""

    n: int
    tasks: list[tuple[np.ndarray, np.ndarray]]  # (A 6×n, b 6)
    limit: tuple[np.ndarray, np.ndarray] | None  # (A 2n×n, upper 2n), lower = -inf
    hard: tuple[np.ndarray, np.ndarray, np.ndarray]  # (M, lower, upper)

    def task_levels(self) -> dict[str, Level]:
        out = {}
        if self.limit is not None:
            A, up = self.limit
            out["limits"] = Level(A, np.full(A.shape[0], -np.inf), up, "limits")
        for i, (A, b) in enumerate(self.tasks):
            out[f"T{i + 1}"] = Level.equality(A, b, f"T{i + 1}")
        return out

    def levels(self) -> list[Level]:
        return list(self.task_levels().values())

    def hard_level(self) -> Level:
        M, lo, hi = self.hard
        return Level(M, lo, hi, "torque_limits")

    def names(self) -> list[str]:
        return (["limits"] if self.limit is not None else []) + [
            f"T{i + 1}" for i in range(len(self.tasks))]


def _jacobian_like(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """An m×n matrix with singular values from 1 down to 0.03 (a task Jacobian's spread)."""
    k = min(m, n)
    U, _ = np.linalg.qr(rng.standard_normal((m, k)))
    V, _ = np.linalg.qr(rng.standard_normal((n, k)))
    return (U * np.logspace(0.0, -1.5, k)) @ V.T


def _inertia_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """An SPD n×n matrix with eigenvalues from 5 down to 0.05 (kg m², armature included)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.logspace(np.log10(5.0), np.log10(0.05), n)) @ Q.T


def synthetic_problem(n: int, levels: int, inequality: bool, seed: int = SEED,
                      variants: int = VARIANTS) -> list[Problem]:
    """``variants`` perturbed copies (consecutive "ticks") of one seeded hierarchy."""
    rng = np.random.default_rng([seed, n, levels, int(inequality)])
    tasks = [(_jacobian_like(rng, ROWS, n), 5.0 * rng.standard_normal(ROWS))
             for _ in range(levels)]
    M = _inertia_like(rng, n)
    h = 10.0 * rng.standard_normal(n)
    dirs = [(rng.standard_normal((ROWS, n)), rng.standard_normal(ROWS)) for _ in range(levels)]
    # the joint-limit-like level: bounds from the equality stack's own answer, a few cutting it
    x_eq = HierarchicalQP(n).solve([Level.equality(A, b) for A, b in tasks]).x
    cut = rng.choice(n, size=max(1, n // 7), replace=False)
    up = np.abs(x_eq) + 1.0 + rng.uniform(0.0, 2.0, n)
    lo = -(np.abs(x_eq) + 1.0 + rng.uniform(0.0, 2.0, n))
    side = rng.integers(0, 2, cut.size)
    up[cut[side == 0]] = x_eq[cut[side == 0]] - 0.5
    lo[cut[side == 1]] = x_eq[cut[side == 1]] + 0.5
    lo, up = np.minimum(lo, up - 0.1), np.maximum(up, lo + 0.1)
    limit = (np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([up, -lo])) if inequality else None

    def perturbed(v: int) -> list[tuple[np.ndarray, np.ndarray]]:
        eps = 0.002 * v  # a small drift per tick, like a moving robot
        return [(A + eps * dA / math.sqrt(n), b + eps * db) for (A, b), (dA, db) in zip(tasks, dirs)]

    # torque limits with margin at every level's point of the cascade, with and without the
    # limit level, in the old and the swapped order, first and last variant: inactive all
    # along, as on most ticks of the controller (the cascade checks them and moves on; they
    # bind in a QP only when a task demands too much)
    tau_abs = np.zeros(n)
    for v in (0, variants - 1):
        eq_levels = [Level.equality(A, b) for A, b in perturbed(v)]
        stacks = [eq_levels]
        if levels >= 3:  # the transition tick's new stack (task levels 2 and 3 swapped)
            stacks.append([eq_levels[0], eq_levels[2], eq_levels[1]] + eq_levels[3:])
        if limit is not None:
            top = [Level(limit[0], np.full(2 * n, -np.inf), limit[1])]
            stacks += [top + st for st in stacks]
        for stack in stacks:
            solver = HierarchicalQP(n)
            for k in range(1, len(stack) + 1):
                tau_abs = np.maximum(tau_abs, np.abs(M @ solver.solve(stack[:k]).x + h))
    tau_max = 1.5 * tau_abs + 20.0
    out = [Problem(n, perturbed(v), limit, (M, -tau_max - h, tau_max - h)) for v in range(variants)]
    return out



def transition_plan(names: list[str]):
    """The swap of task levels 2 and 3 (the inequality level, if any, stays on top): its
    blended cascade at β = ``TRANSITION_BETA`` is what a transition point times (eq. 17)."""
    from hqp_bench.transition.plans import TransitionPlan

    top = 1 if names[0] == "limits" else 0  # the inequality level stays on top
    new = list(names)
    new[top + 1], new[top + 2] = new[top + 2], new[top + 1]
    return TransitionPlan.build(names, new)
