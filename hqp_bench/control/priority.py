"""Priority violation during a transition: how far a task that is not part of the change departs
from what the strict hierarchy gives it (docs/transitions.md, "Priority violation").

On a transition tick with applied acceleration ``q̈`` (the command), for every task ``k`` the
plan keeps (kind ``keep``: the same tasks of both stacks above it), with ``H_k`` every task
above it in the old or the new stack (a task inserted above it, a replacing task, counts: the
blended cascade holds both above it), ``y_i = J_i q̈`` and each task's own bounds
``[l_i, u_i]`` (J̇q̇ moved to them):

* its slack as applied: ``w_k = clip(y_k, l_k, u_k) - y_k``;
* the strict hierarchy's slack given what the tasks above it get: the smallest ``||w_k||``
  over the q̈ that keep the hard rows (torque limits) and give every task ``i`` of ``H_k``
  (and the avoidance rows, if any) its applied slack, ``l_i - w_i <= J_i q̈ <= u_i - w_i`` (the
  cascade's own rule for a solved level: for an equality task, ``J_i q̈ = y_i``);
* its violation: ``max(0, ||w_k|| - ||w_k*||)`` in the task's units (m/s², rad/s²).

Zero means no lower-priority task took anything from ``k``: the strict hierarchy's definition
(Kim et al. Sec. I-B, "the lower priority task cannot affect the higher priority tasks"), read
for the tasks the change leaves in place. The measurement is a diagnostic: it runs after the
controller's clock has stopped and changes nothing it commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from hqp_bench.qp.problem import Level
from hqp_bench.transition.plans import KEEP, TransitionPlan

if TYPE_CHECKING:
    from hqp_bench.qp.hqp import HierarchicalQP


def kept_slack(level: Level, x: np.ndarray) -> Level:
    """``level`` as a solved higher level at ``x``: its bounds shifted by its slack there."""
    y = level.A @ x
    w = np.clip(y, level.lower, level.upper) - y
    return Level(level.A, level.lower - w, level.upper - w, level.name)


@dataclass
class PriorityViolation:
    """The largest priority violation (see the module) over a run's transition ticks."""

    max_violation: float = 0.0
    t_max: float = float("nan")
    ticks: int = 0  # transition ticks with at least one kept task measured
    per_task: dict[str, float] = field(default_factory=dict)
    failures: int = 0  # reference solves that failed (their ticks are not counted)

    def measure(self, t: float, plan: TransitionPlan, qdd: np.ndarray,
                level: Callable[[str], Level], hard: Level | None, avoid: Level | None,
                hqp: "HierarchicalQP") -> None:
        """Measure the kept tasks of ``plan`` at applied acceleration ``qdd``."""
        kept = [n for n in plan.order if plan.kind[n] == KEEP]
        if not kept:
            return
        worst = 0.0
        for k in kept:
            above = set(plan.old[:plan.old.index(k)]) | set(plan.new[:plan.new.index(k)])
            state = hqp.begin(hard, "priority")
            if avoid is not None:
                state = hqp.push(state, kept_slack(avoid, qdd), "priority")
            for name in plan.order:
                if name in above:
                    state = hqp.push(state, kept_slack(level(name), qdd), "priority")
            own = level(k)
            state = hqp.push(state, own, "priority")
            if not state.ok:
                self.failures += 1
                return
            best = float(np.linalg.norm(own.slack(state.x)))
            applied = float(np.linalg.norm(own.slack(qdd)))
            v = max(0.0, applied - best)
            self.per_task[k] = max(self.per_task.get(k, 0.0), v)
            worst = max(worst, v)
        self.ticks += 1
        if worst > self.max_violation:
            self.max_violation, self.t_max = worst, t


__all__ = ["PriorityViolation", "kept_slack"]
