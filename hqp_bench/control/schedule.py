"""The controller's schedule of stack changes: queued requests and the running transition.

Requests are queued: one that arrives while another transition runs starts when that one has
ended (at its own start time or later), from the stack the previous one produced. A request is
validated against the stack it applies to when it is made (:meth:`Controller.request`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

from hqp_bench.signals.events import Event
from hqp_bench.transition.plans import ARRIVE, DEPART, TransitionPlan
from hqp_bench.transition.profiles import Activation
from hqp_bench.transition.strategies import Strategy, strategy as strategy_named


@dataclass
class TransitionRequest:
    """A stack change: reach ``new_stack`` between ``start`` and ``start + duration``."""

    new_stack: tuple[str, ...]
    start: float
    duration: float
    profile: str = "smoothstep"
    strategy: str = "continuous"
    label: str = ""


@dataclass
class RunningTransition:
    """The transition being carried out: its request, plan (eqs. 11-17), activation and the
    request's registered strategy (looked up once, when it starts: the controller asks it
    several things every tick)."""

    request: TransitionRequest
    plan: TransitionPlan
    activation: Activation
    strategy: Strategy

    @property
    def key(self) -> tuple:
        """What the running transition's cascades are built from (a tick program's key)."""
        return self.plan.old, self.plan.new, self.request.strategy


class TransitionSchedule:
    """Queued requests and the running transition (at most one at a time)."""

    def __init__(self) -> None:
        self.queue: deque[TransitionRequest] = deque()
        self.running: RunningTransition | None = None
        self.last_end = float("-inf")  # when the last transition ended

    def planned_stack(self, stack: tuple[str, ...]) -> tuple[str, ...]:
        """The stack once every running and queued transition has ended (``stack``: now)."""
        if self.queue:
            return self.queue[-1].new_stack
        if self.running is not None:
            return self.running.request.new_stack
        return stack

    def advance(self, t: float, stack: tuple[str, ...], events: list[Event],
                check_stack: Callable[[Sequence[str], str], None]) -> tuple[float, tuple[str, ...]]:
        """Start and finish transitions at time ``t``: returns the running transition's profile
        value s (0 without one) and the stack after any that ended (restructured exactly when
        β reaches its end value, where the blended problem equals the new one)."""
        while True:
            if self.running is None:
                if not self.queue or self.queue[0].start > t:
                    return 0.0, stack
                req = self.queue.popleft()
                check_stack(req.new_stack, "requested stack")
                plan = TransitionPlan.build(stack, req.new_stack)
                # A request delayed by the one before it starts on the tick that one ended.
                start = t if req.start < self.last_end else req.start
                act = Activation(start, req.duration, req.profile)
                strategy = strategy_named(req.strategy)
                self.running = RunningTransition(req, plan, act, strategy)
                events.append(Event(t, "transition_start",
                                    f"{req.label} [{req.strategy}, {req.duration:g} s]"))
                for name in plan.order:
                    if plan.kind[name] == ARRIVE and name not in plan.old:
                        events.append(Event(t, "task_inserted", name))
                if strategy.instant:
                    self.running.activation = Activation(act.start, 0.0, req.profile)
            run = self.running
            s = run.activation(t)
            if s < 1.0:
                return s, stack
            for name in run.plan.order:
                if run.plan.kind[name] == DEPART and name not in run.plan.new:
                    events.append(Event(t, "task_removed", name))
            stack = run.request.new_stack
            self.last_end = t
            events.append(Event(t, "transition_end", run.request.label))
            self.running = None


__all__ = ["RunningTransition", "TransitionRequest", "TransitionSchedule"]
