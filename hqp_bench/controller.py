"""The HQP inverse-dynamics controller: owns the stack of tasks and its transitions.

Each tick (:meth:`Controller.step`): update the robot model from the measured state, build the
acceleration-level rows of the tasks the tick needs, solve the cascade(s) with the torque
limits as hard rows (``-τ_max <= M q̈ + h <= τ_max``, eq. 8 with τ eliminated), and return
``τ = M q̈ + h`` with diagnostics. Stack changes are *requests*: each becomes a
:class:`~hqp_bench.transition.TransitionPlan` blended over its duration with one of three
strategies (``continuous``: the paper's eqs. 11-17; ``abrupt``: the new stack at once;
``interpolate``: ``(1-β) q̈_old + β q̈_new``, ref. [7] of the paper).

Requests are queued: one that arrives while another transition runs starts when that one has
ended (at its own start time or later), from the stack the previous one produced. Queued
requests are validated against that stack when they are made, so an invalid request raises at
once and leaves the running stack untouched.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from hqp_bench.hqp import CascadeState, HierarchicalQP, HQPStatus, Level
from hqp_bench.robot import RobotModel
from hqp_bench.tasks.base import Task
from hqp_bench.transition import (
    ARRIVE, DEPART, STRATEGIES, Activation, CascadeSolver, Entry, TransitionPlan, blended_spec,
    plain_spec,
)


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t``: kind in {transition_start, transition_end,
    task_inserted, task_removed, fallback, recovered, saturation}."""

    t: float
    kind: str
    detail: str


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
class _Running:
    request: TransitionRequest
    plan: TransitionPlan
    activation: Activation


@dataclass
class ControlOutput:
    """One tick's command and diagnostics."""

    tau: np.ndarray
    qdd: np.ndarray
    status: HQPStatus
    n_qp: int
    n_backend_qp: int
    solve_time: float  # seconds of wall clock spent in step()
    stack: tuple[str, ...]  # structural order, highest priority first
    betas: dict[str, float]  # activation of every task in use this tick
    errors: dict[str, float]  # task-error norm of every task in use this tick
    in_transition: bool
    fallback: bool = False
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED


class Controller:
    """Strict HQP inverse-dynamics controller over an ordered stack of tasks (eq. 8)."""

    def __init__(self, robot: RobotModel, tasks: Sequence[Task], stack: Sequence[str],
                 backend: str = "proxsuite", torque_limits: bool = True,
                 strategy: str = "continuous", fallback_damping: float = 5.0) -> None:
        self.robot = robot
        self.tasks: dict[str, Task] = {}
        for task in tasks:
            if task.name in self.tasks:
                raise ValueError(f"two tasks are named {task.name!r}")
            self.tasks[task.name] = task
        self._check_stack(stack, "initial stack")
        self.stack: tuple[str, ...] = tuple(stack)
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; choose one of {list(STRATEGIES)}")
        self.default_strategy = strategy
        self.hqp = HierarchicalQP(robot.n, backend=backend)
        self.torque_limits = torque_limits
        self.fallback_damping = fallback_damping
        self.events: list[Event] = []
        self._queue: deque[TransitionRequest] = deque()
        self._running: _Running | None = None
        self._started = False
        self._rows: dict[str, Level] = {}
        self._t = 0.0
        self._last_end = -np.inf
        self.last_state: CascadeState | None = None

    # ------------------------------------------------------------------ requests
    def _check_stack(self, stack: Sequence[str], what: str) -> None:
        if len(stack) == 0:
            raise ValueError(f"{what} is empty")
        unknown = [n for n in stack if n not in self.tasks]
        if unknown:
            raise ValueError(f"{what}: unknown task(s) {unknown}; known: {sorted(self.tasks)}")
        if len(set(stack)) != len(stack):
            raise ValueError(f"{what}: a task appears twice in {list(stack)}")

    @property
    def planned_stack(self) -> tuple[str, ...]:
        """The stack once every running and queued transition has ended."""
        if self._queue:
            return self._queue[-1].new_stack
        if self._running is not None:
            return self._running.request.new_stack
        return self.stack

    def request(self, new_stack: Sequence[str], start: float, duration: float,
                profile: str = "smoothstep", strategy: str | None = None,
                label: str = "") -> TransitionRequest:
        """Queue a change to ``new_stack`` (any reorder, insertion and removal at once)."""
        strategy = strategy or self.default_strategy
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; choose one of {list(STRATEGIES)}")
        self._check_stack(new_stack, "requested stack")
        Activation(start, duration, profile)  # validates profile and numbers
        base = self.planned_stack
        if tuple(new_stack) == base:
            raise ValueError(f"requested stack {list(new_stack)} is the stack already planned")
        req = TransitionRequest(tuple(new_stack), float(start), float(duration), profile,
                                strategy, label or _describe(base, tuple(new_stack)))
        self._queue.append(req)
        return req

    def insert(self, name: str, level: int, start: float, duration: float, **kw) -> TransitionRequest:
        """Insert task ``name`` at 0-based ``level`` of the planned stack (eq. 11)."""
        base = list(self.planned_stack)
        if name in base:
            raise ValueError(f"task {name!r} is already in the stack {base}")
        if not 0 <= level <= len(base):
            raise ValueError(f"level {level} out of range 0..{len(base)} for stack {base}")
        base.insert(level, name)
        return self.request(base, start, duration, **kw)

    def remove(self, name: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Remove task ``name`` (eq. 11 with β falling)."""
        base = list(self.planned_stack)
        if name not in base:
            raise ValueError(f"task {name!r} is not in the stack {base}")
        base.remove(name)
        return self.request(base, start, duration, **kw)

    def replace(self, old: str, new: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Replace task ``old`` by ``new`` at the same level (eqs. 13-16)."""
        base = list(self.planned_stack)
        if old not in base:
            raise ValueError(f"task {old!r} is not in the stack {base}")
        if new in base:
            raise ValueError(f"task {new!r} is already in the stack {base}")
        base[base.index(old)] = new
        return self.request(base, start, duration, **kw)

    def swap(self, a: str, b: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Swap the priorities of tasks ``a`` and ``b`` (eq. 17)."""
        base = list(self.planned_stack)
        for name in (a, b):
            if name not in base:
                raise ValueError(f"task {name!r} is not in the stack {base}")
        i, j = base.index(a), base.index(b)
        base[i], base[j] = base[j], base[i]
        return self.request(base, start, duration, **kw)

    @property
    def in_transition(self) -> bool:
        return self._running is not None

    # ------------------------------------------------------------------ the tick
    def _advance_transitions(self, t: float) -> float:
        """Start/finish transitions at time t; returns the running profile value s."""
        while True:
            if self._running is None:
                if not self._queue or self._queue[0].start > t:
                    return 0.0
                req = self._queue.popleft()
                self._check_stack(req.new_stack, "requested stack")
                plan = TransitionPlan.build(self.stack, req.new_stack)
                # A request delayed by the one before it starts on the tick that one ended.
                start = t if req.start < self._last_end else req.start
                act = Activation(start, req.duration, req.profile)
                self._running = _Running(req, plan, act)
                self.events.append(Event(t, "transition_start",
                                         f"{req.label} [{req.strategy}, {req.duration:g} s]"))
                for name in plan.order:
                    if plan.kind[name] == ARRIVE and name not in plan.old:
                        self.events.append(Event(t, "task_inserted", name))
                if req.strategy == "abrupt":
                    act = Activation(act.start, 0.0, req.profile)
                    self._running.activation = act
            run = self._running
            s = run.activation(t)
            if s < 1.0:
                return s
            # β reached its end value: restructure now (the blended problem equals the new one).
            for name in run.plan.order:
                if run.plan.kind[name] == DEPART and name not in run.plan.new:
                    self.events.append(Event(t, "task_removed", name))
            self.stack = run.request.new_stack
            self._last_end = t
            self.events.append(Event(t, "transition_end", run.request.label))
            self._running = None

    def _level(self, entry: Entry) -> Level:
        lvl = self._rows.get(entry.task)
        if lvl is None:
            task = self.tasks[entry.task]
            lvl = task.rows(self.robot, self._t).level(entry.task)
            self._rows[entry.task] = lvl
        return lvl

    def _hard(self) -> Level | None:
        if not self.torque_limits:
            return None
        r = self.robot
        return Level(r.M, -r.limits.tau_max - r.h, r.limits.tau_max - r.h, "torque_limits")

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> ControlOutput:
        """One control tick at time t from the measured joint state."""
        t0 = time.perf_counter()
        robot = self.robot
        robot.update(q, qd)
        if not self._started:
            for task in self.tasks.values():
                if task.name in self.stack:
                    task.start(robot, t)
            self._started = True
        self._t = t
        self._rows = {}
        s = self._advance_transitions(t)
        cs = CascadeSolver(self.hqp, self._hard(), self._level)
        betas: dict[str, float] = {}
        run = self._running
        if run is None:
            state = cs.solve(plain_spec(self.stack), "main")
            qdd = state.x
            betas = {name: 1.0 for name in self.stack}
        else:
            plan = run.plan
            strategy = run.request.strategy
            betas = plan.betas(s)
            if strategy == "continuous":
                state = cs.solve(blended_spec(plan, s), "blend")
                qdd = state.x
            else:  # interpolate (abrupt has zero duration and never gets here)
                old = cs.solve(plain_spec(plan.old), "old")
                new = cs.solve(plain_spec(plan.new), "new")
                state = old if not old.ok else new
                qdd = (1.0 - s) * old.x + s * new.x
        self.last_state = state
        fallback = not state.ok or not np.all(np.isfinite(qdd))
        if fallback:
            tau = np.clip(robot.h - self.fallback_damping * robot.qd,
                          -robot.limits.tau_max, robot.limits.tau_max)
            qdd = np.linalg.solve(robot.M, tau - robot.h)
            status = state.status if not state.ok else HQPStatus.NUMERICAL
        else:
            tau = robot.inverse_dynamics(qdd)
            if self.torque_limits:
                # The hard rows hold to the solver tolerance (~1e-7 relative); clip that rounding
                # so the drive does not report it as saturation.
                np.clip(tau, -robot.limits.tau_max, robot.limits.tau_max, out=tau)
            status = HQPStatus.SOLVED
        errors = {name: self.tasks[name].error_norm for name in self._rows}
        return ControlOutput(
            tau=tau, qdd=qdd, status=status, n_qp=cs.n_qp, n_backend_qp=cs.n_backend_qp,
            solve_time=time.perf_counter() - t0, stack=self.stack, betas=betas, errors=errors,
            in_transition=run is not None, fallback=fallback, message=state.message,
        )


def _describe(old: tuple[str, ...], new: tuple[str, ...]) -> str:
    return f"{' < '.join(old)} -> {' < '.join(new)}"
