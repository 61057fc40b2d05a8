"""The HQP inverse-dynamics controller: owns the stack of tasks and its transitions.

Each tick (:meth:`Controller.step`): update the robot model from the measured state, build the
acceleration-level rows of the tasks the tick needs, solve the cascade(s) with the torque
limits as hard rows (``-τ_max <= M q̈ + h <= τ_max``, eq. 8 with τ eliminated; a transition's
reference cascades take them widened by ``1 / (1 - β)``, see :class:`ReferenceUse`), and return
``τ = M q̈ + h`` with diagnostics. Stack changes are *requests*: each becomes a
:class:`~hqp_bench.transition.plans.TransitionPlan` carried out over its duration by one of the
registered strategies (:mod:`hqp_bench.transition.strategies`: ``continuous``, the paper's eqs.
11-17; ``abrupt``, the new stack at once; ``interpolate``, ref. [7]; ``jarquin``, [9]; ``idv``,
[8]; ``weighted``, soft priorities). A strategy that ``solves_itself`` takes its transition
ticks through its own numpy solve, not the tick program.

Requests are queued: one that arrives while another transition runs starts when that one has
ended (at its own start time or later), from the stack the previous one produced. Queued
requests are validated against that stack when they are made, so an invalid request raises at
once and leaves the running stack untouched.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from hqp_bench.control import stack_edits
from hqp_bench.control.avoidance_level import AVOID, AvoidanceLevel
from hqp_bench.control.fallback import ControllerFault, FallbackPolicy
from hqp_bench.control.output import ControlOutput
from hqp_bench.control.programs import ProgramCache, structure_key
from hqp_bench.control.reference_use import ReferenceUse
from hqp_bench.control.schedule import TransitionRequest, TransitionSchedule
from hqp_bench.control.tick_specs import tick_specs
from hqp_bench.arrays import all_finite, clip_into
from hqp_bench.signals.events import Event
from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels.build import rows_kernel
from hqp_bench.kernels.codes import BAD_ROWS, NON_FINITE, PRM_BLEND_DAMPING, PRM_HEADER, SOLVED
from hqp_bench.kernels.workspace import NO_LIMITS
from hqp_bench.qp.damping import TransitionDamping
from hqp_bench.qp.hqp import HierarchicalQP, HQPStatus, Level
from hqp_bench.transition.betas import BetaSource, BetaValues
from hqp_bench.transition.program import ONE_MINUS_S_SLOT, S_SLOT
from hqp_bench.tasks.base import Task
from hqp_bench.limits.avoidance import AvoidanceSource
from hqp_bench.tasks.base import TaskRows
from hqp_bench.limits.singularity import SingularityAvoidance
from hqp_bench.transition.strategies import (NotApplicable, StackFacts, Strategy, StrategyTick,
                                             strategy as strategy_named)
from hqp_bench.transition.profiles import Activation, smoothstep
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import Entry, Spec


class Controller:
    """Strict HQP inverse-dynamics controller over an ordered stack of tasks (eq. 8)."""

    def __init__(self, robot: RobotModel, tasks: Sequence[Task], stack: Sequence[str],
                 backend: str = "proxsuite", torque_limits: bool = True,
                 strategy: str = "continuous", fallback_damping: float = 5.0,
                 fallback_decay: float = 0.05, on_fault: str = "continue",
                 avoidance: Sequence[AvoidanceSource] = (), singularity: Sequence[SingularityAvoidance] = (),
                 startup_ramp: float = 0.2, core: str = "compiled",
                 transition_damping: TransitionDamping = TransitionDamping()) -> None:
        self.robot = robot
        self.tasks: dict[str, Task] = {}
        for task in tasks:
            if task.name in self.tasks:
                raise ValueError(f"two tasks are named {task.name!r}")
            dim = getattr(task, "dim", None)
            if not isinstance(dim, (int, np.integer)) or isinstance(dim, bool) or dim < 1:
                raise ValueError(f"task {task.name!r}: dim must be its number of rows, an int "
                                 f">= 1 (got {dim!r})")
            self.tasks[task.name] = task
        if AVOID in self.tasks:
            raise ValueError(stack_edits.reserved_name_problem(AVOID))
        self._check_stack(stack, "initial stack")
        self.avoidance = list(avoidance)
        self.avoid = AvoidanceLevel(self.avoidance)  # this tick's avoidance rows
        # Avoidance rows already active on the first tick have no earlier solution to blend
        # from: their activation is faded in over this many seconds after the start.
        self.startup_ramp = float(startup_ramp)
        self._t_start: float | None = None
        self.singularity = {sa.task: sa for sa in singularity}
        self._singular_keys = {name: f"{name}:singular" for name in self.singularity}  # β keys
        for name in self.singularity:
            if name not in self.tasks:
                raise ValueError(f"singularity avoidance names unknown task {name!r}")
        self.stack: tuple[str, ...] = tuple(stack)
        strategy_named(strategy)  # validates the name
        self.default_strategy = strategy
        self.hqp = HierarchicalQP(robot.n, backend=backend, core=core)
        self.torque_limits = torque_limits
        # damped least squares in a transition's cascades near a rank loss (hqp_bench.qp.damping)
        self.transition_damping = transition_damping
        self.fallback = FallbackPolicy(fallback_damping, fallback_decay, on_fault)
        self.events: list[Event] = []
        self.schedule = TransitionSchedule()
        self._started = False
        self._rows: dict[str, Level] = {}
        self._task_rows: dict[str, TaskRows] = {}
        self._t = 0.0
        # the compiled core solves a tick's cascades in one call (hqp_bench.transition.program); False:
        # through CascadeSolver and the reference core (the path every other core and fault takes)
        self.use_programs = core == "compiled"
        # the compiled row assembly (hqp_bench.kernels.rows) with the compiled core, else None
        self.rows_kernel = rows_kernel() if self.use_programs else None
        # (None with another core: a model or source used by a compiled controller before
        # goes back to its own numpy and MuJoCo calls)
        for src in [robot, *self.avoidance, *self.singularity.values()]:
            src.use_compiled(self.rows_kernel)
        self.programs = ProgramCache(self._tick_specs, lambda name: self._task_rows_of(name).m,
                                     lambda prm: self.hqp.kernel_header(self.transition_damping,
                                                                        prm[:PRM_HEADER]),
                                     robot.n, robot.n if torque_limits else 0)
        self.n_program_misses = 0  # ticks the tick program handed to the checked path
        self._written: list[str] = []
        self._scratch: dict[str, TaskRows] = {}  # per task: rows written by write_rows
        self.reference_use = ReferenceUse()
        # PriorityViolation (hqp_bench.control.priority) measured on transition ticks, or None
        self.priority = None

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
    def on_fault(self) -> str:
        """``continue`` (fall back and go on) or ``stop`` (raise :class:`ControllerFault`)."""
        return self.fallback.on_fault

    @property
    def planned_stack(self) -> tuple[str, ...]:
        """The stack once every running and queued transition has ended."""
        return self.schedule.planned_stack(self.stack)

    def request(self, new_stack: Sequence[str], start: float, duration: float,
                profile: str = "smoothstep", strategy: str | None = None,
                label: str = "") -> TransitionRequest:
        """Queue a change to ``new_stack`` (any reorder, insertion and removal at once)."""
        strategy = strategy or self.default_strategy
        strategy_named(strategy)  # validates the name
        self._check_stack(new_stack, "requested stack")
        Activation(start, duration, profile)  # validates profile and numbers
        base = self.planned_stack
        if tuple(new_stack) == base:
            raise ValueError(f"requested stack {list(new_stack)} is the stack already planned")
        # (a source with enabled False only measures: no rows, as the scenario check counts)
        facts = StackFacts(tuple(src.name for src in self.avoidance
                                 if getattr(src, "enabled", True)), tuple(self.singularity))
        if why := strategy_named(strategy).applicable(base, tuple(new_stack), facts):
            raise NotApplicable(f"strategy {strategy!r} is not applicable: {why}")
        req = TransitionRequest(tuple(new_stack), float(start), float(duration), profile,
                                strategy, label or _describe(base, tuple(new_stack)))
        self.schedule.queue.append(req)
        return req

    def insert(self, name: str, level: int, start: float, duration: float, **kw) -> TransitionRequest:
        """Insert task ``name`` at 0-based ``level`` of the planned stack (eq. 11)."""
        return self.request(stack_edits.insert(self.planned_stack, name, level), start, duration, **kw)

    def remove(self, name: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Remove task ``name`` (eq. 11 with β falling)."""
        return self.request(stack_edits.remove(self.planned_stack, name), start, duration, **kw)

    def replace(self, old: str, new: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Replace task ``old`` by ``new`` at the same level (eqs. 13-16)."""
        return self.request(stack_edits.replace(self.planned_stack, old, new), start, duration, **kw)

    def swap(self, a: str, b: str, start: float, duration: float, **kw) -> TransitionRequest:
        """Swap the priorities of tasks ``a`` and ``b`` (eq. 17)."""
        return self.request(stack_edits.swap(self.planned_stack, a, b), start, duration, **kw)

    @property
    def in_transition(self) -> bool:
        return self.schedule.running is not None

    # ------------------------------------------------------------------ the tick
    def _advance_transitions(self, t: float) -> float:
        """Start/finish transitions at time t; returns the running profile value s."""
        s, self.stack = self.schedule.advance(t, self.stack, self.events, self._check_stack)
        return s

    @property
    def diagnostic_names(self) -> list[str]:
        """Names of the β / error columns a trace keeps: tasks, then avoidance sources."""
        names = list(self.tasks)
        names += [src.name for src in self.avoidance]
        names += list(self._singular_keys.values())
        return names

    def _task_rows_of(self, name: str) -> TaskRows:
        rows = self._task_rows.get(name)
        if rows is None:
            task = self.tasks[name]
            if self.use_programs:  # the compiled row assembly, as the tick program takes it
                rows = self._scratch.get(name)
                if rows is None:
                    m, n = task.dim, self.robot.n
                    rows = self._scratch[name] = TaskRows(np.zeros((m, n)), np.zeros(m),
                                                          np.zeros(m), np.zeros(m))
                task.write_rows(self.robot, self._t, rows.J, rows.lower, rows.upper)
                # an equality task's two bounds are one array (as TaskRows.level expects);
                # compared as lists (NaN equal to nothing, as in np.array_equal, which costs
                # about 10 µs in the loop)
                lower, upper = rows.lower, rows.upper
                rows = TaskRows(rows.J, rows.Jdqd, lower,
                                lower if lower.tolist() == upper.tolist() else upper)
            else:
                rows = task.rows(self.robot, self._t)
            self._task_rows[name] = rows
        return rows

    def _level(self, entry: Entry) -> Level:
        key = entry.task if not entry.rows else f"{entry.task}|{entry.rows}"
        lvl = self._rows.get(key)
        if lvl is not None:
            return lvl
        if entry.task == AVOID:
            lvl = self.avoid.level(self.robot.n)
        elif entry.rows:
            rows = self._task_rows_of(entry.task)
            sa = self.singularity[entry.task]
            if np.any(rows.lower != rows.upper):
                raise ValueError(f"singularity avoidance needs an equality task; {entry.task!r} "
                                 "has inequality rows")
            J, b = sa.split(rows.J, rows.lower - rows.Jdqd)
            if entry.rows == "ns":
                J, b = J[: sa.n_kept], b[: sa.n_kept]
            lvl = Level.equality(J, b, key)
        else:
            lvl = self._task_rows_of(entry.task).level(entry.task)
        self._rows[key] = lvl
        return lvl

    def _fault(self, t: float, t0: float, why: str,
               status: HQPStatus = HQPStatus.NUMERICAL) -> ControlOutput:
        """The tick's output from the safe fallback (:class:`~hqp_bench.control.fallback.
        FallbackPolicy`: the last good torque decaying into gravity compensation)."""
        tau, qdd = self.fallback.command(self.robot, t, why, self.events)
        return ControlOutput(
            tau=tau, qdd=qdd, status=status, n_qp=0, n_backend_qp=0,
            solve_time=time.perf_counter() - t0, stack=self.stack, betas={}, errors={},
            in_transition=self.schedule.running is not None, fallback=True, message=why)

    def _hard(self) -> Level | None:
        """Torque limits as hard rows on q̈: ``-τ_max - h <= M q̈ <= τ_max - h``."""
        if not self.torque_limits:
            return None
        r = self.robot
        tau_max = r.limits.tau_max
        # the rows are proper inequalities iff every τ_max > 0 (checked each tick: the limits
        # may be changed in place)
        return Level.trusted(r.M, -tau_max - r.h, tau_max - r.h, "torque_limits",
                             inequalities=bool(tau_max.min() > 0.0))

    def _tick_specs(self, betas: BetaSource, n_group: int, split: dict[str, tuple[int, int]]
                    ) -> tuple[tuple[Spec, ...], Strategy | None]:
        """This tick's roots and their strategy (:func:`~hqp_bench.control.tick_specs.
        tick_specs` of the stack and the running transition)."""
        return tick_specs(self.stack, self.schedule.running, betas, n_group, split)

    def _solve_cascades(self, s: float, group_beta: tuple[float, ...],
                        split: dict[str, tuple[int, int, float]]):
        """The tick's cascades by :class:`CascadeSolver` (the reference core, any backend; the
        path of every core but the compiled one, and of a tick the compiled program does not
        settle). Returns (q̈, state, n_qp, n_backend_qp):
        ``state`` is the first root that failed, else the last root."""
        run = self.schedule.running
        if run is not None and (own := run.strategy).solves_itself:
            st = own.solve(StrategyTick(run.plan, s, lambda name: self._level(Entry(name)),
                                        self._hard(), self.hqp))
            return st.x, st, st.n_qp, st.n_backend
        values = BetaValues(s, group_beta, tuple([beta for _, _, beta in split.values()]))
        roots, strat = self._tick_specs(values, len(group_beta),
                                   {name: (kept, sing) for name, (kept, sing, _) in split.items()})
        cs = CascadeSolver(self.hqp, self._hard(), self._level, damping=self.transition_damping,
                           blend_damping=self._blend_damping(s))
        if strat is None:
            states = [cs.solve(roots[0], "main")]
        elif len(roots) == 1:
            states = [cs.solve(roots[0], "blend")]
        else:
            states = [cs.solve(root, f"root{i}") for i, root in enumerate(roots)]
        failed = [st for st in states if not st.ok]
        state = failed[0] if failed else states[-1]
        qdd = states[0].x if strat is None else strat.combine(s, [st.x for st in states])
        refs = [st.x for (_, weight), st in cs.solved() if weight < 1.0 and st.ok]
        if refs and self.torque_limits:
            self._note_references(np.array(refs))
        if strat is not None:
            self.reference_use.add_damping(self._t, max(st.withheld for _, st in cs.solved()))
        return qdd, state, cs.n_qp, cs.n_backend_qp

    def _blend_damping(self, s: float) -> float:
        """Λ² of the blended cascade at profile value ``s`` during a running transition of a
        strategy that damps, with torque limits (else 0: the exact cascade)."""
        run = self.schedule.running
        if run is None or not self.torque_limits or not run.strategy.damped:
            return 0.0
        return self.transition_damping.blend_strength(s)

    def _note_references(self, xs: np.ndarray) -> None:
        """Add this tick's reference solutions (rows of ``xs``) to :attr:`reference_use`."""
        robot = self.robot
        tau = xs @ robot.M.T
        tau += robot.h
        np.abs(tau, out=tau)
        tau /= robot.limits.tau_max
        self.reference_use.add(self._t, float(tau.max()))

    def _solve_program(self, t: float, s: float, group_beta: tuple[float, ...],
                       split: dict[str, tuple[int, int, float]]
                       ) -> tuple[np.ndarray, np.ndarray | None, int, int] | None:
        """The tick's cascades and its torque in one call of the compiled core
        (:class:`TickProgram`): (q̈, τ or None where q̈ or τ is not finite, n_qp, 0), or None
        when that call does not settle the cascades (bad rows, a level the kernel hands to
        the QP backend): the tick is then solved by :meth:`_solve_cascades`."""
        prog = self.programs.get(structure_key(self.stack, self.schedule.running, s, group_beta,
                                               split))
        robot = self.robot
        for kind, name, A, lo, hi in prog.views:
            if kind == "task":
                rows = self._task_rows.get(name)
                if rows is None:  # not needed before in this tick: straight into the buffer
                    self.tasks[name].write_rows(robot, t, A, lo, hi)
                    self._written.append(name)
                else:
                    A[:] = rows.J
                    np.subtract(rows.lower, rows.Jdqd, out=lo)
                    np.subtract(rows.upper, rows.Jdqd, out=hi)
            elif kind == "rot":
                rows = self._task_rows_of(name)
                if rows.lower is not rows.upper:
                    return None  # the slow path names the fault
                # eqs. 21-22, Qᵀ J and Qᵀ b, straight into the buffer
                self.rows_kernel.split_rows(self.singularity[name].Q, rows.J, rows.lower,
                                            rows.Jdqd, A, lo, hi)
            else:
                self.avoid.write(A, lo, hi)
        prm = prog.prm
        prm[S_SLOT] = s
        prm[ONE_MINUS_S_SLOT] = 1.0 - s
        prm[PRM_BLEND_DAMPING] = self._blend_damping(s)
        if group_beta:
            prm[prog.group_slot:prog.group_slot + len(group_beta)] = group_beta
        if split:
            for j, (_, _, beta) in enumerate(split.values()):
                prm[prog.split_slot + j] = beta
        # the kernel writes the torque-limit rows and forms τ (eq. 6) itself
        status = prog.run(self.hqp._kernel, self.hqp.workspace, robot.M, robot.h,
                          robot.limits.tau_max if self.torque_limits else NO_LIMITS)
        if status == NON_FINITE:  # solved, but q̈ or τ is not finite: the tick falls back
            return prog.tq[0].copy(), None, prog.n_qp, 0
        if status != SOLVED:
            if status != BAD_ROWS:  # the kernel hands the tick to the QP backend
                self.hqp.n_reference += 1
            return None
        if prog.has_references and self.torque_limits:
            excess = prog.tq[2, 0]  # the kernel's (0: no reference cascade solved)
            if excess > 0.0:
                self.reference_use.add(t, float(excess))
        if self.schedule.running is not None:
            self.reference_use.add_damping(t, float(prog.tq[2, 1]))
        if prog.roots.shape[0] > 1:  # several roots: the kernel leaves their blend and τ to us
            strat = self.schedule.running.strategy
            qdd = strat.combine(s, [prog.x(i) for i in range(prog.roots.shape[0])])
            return qdd, self._torque(qdd), prog.n_qp, 0
        tq = prog.tq[:2].copy()  # the tick's own q̈ and τ (one array, two rows)
        return tq[0], tq[1], prog.n_qp, 0

    def _torque(self, qdd: np.ndarray) -> np.ndarray | None:
        """``τ = M q̈ + h`` (eq. 6), or None when q̈ or τ is not finite. With torque limits the
        hard rows hold to the solver's tolerance (~1e-7 relative): τ is clipped to ``±τ_max``
        so that the drive does not report that rounding as saturation. By the compiled core
        (the tick program's own function) when the tick programs are in use, else by numpy."""
        robot = self.robot
        tau_max = robot.limits.tau_max
        if self.use_programs:
            tq, status = np.empty((2, robot.n)), np.zeros(1, dtype=np.int64)
            self.hqp._kernel._torque(robot.M, robot.h, tau_max if self.torque_limits else NO_LIMITS,
                                     qdd, tq, status)
            return tq[1] if status[0] != NON_FINITE else None
        if not all_finite(qdd):
            return None
        tau = robot.inverse_dynamics(qdd)
        if self.torque_limits:
            clip_into(tau, -tau_max, tau_max, out=tau)
        return tau if all_finite(tau) else None

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> ControlOutput:
        """One control tick at time t from the measured joint state."""
        t0 = time.perf_counter()
        robot = self.robot
        if type(q) is not np.ndarray or q.dtype != np.float64:
            q = np.asarray(q, dtype=float)
        if type(qd) is not np.ndarray or qd.dtype != np.float64:
            qd = np.asarray(qd, dtype=float)
        if q.shape != (robot.n,) or qd.shape != (robot.n,):
            raise ValueError(f"measured state must be {robot.n} positions and velocities, got "
                             f"shapes {q.shape} and {qd.shape}")
        if not robot.update(q, qd):  # (a state that is not finite changes nothing)
            bad = [robot.joint_names[i] for i in np.flatnonzero(~(np.isfinite(q) & np.isfinite(qd)))]
            return self._fault(t, t0, f"non-finite measured state ({', '.join(bad)})")
        if not self._started:
            for task in self.tasks.values():
                if task.name in self.stack:
                    task.start(robot, t)
            self._started = True
            self._t_start = t
        self._t = t
        self._rows = {}
        self._task_rows = {}
        self._written: list[str] = []  # tasks whose rows went straight into a tick program
        s = self._advance_transitions(t)
        avoid = self.avoid.update(robot, t, self.events)
        ramp = 1.0
        if self.startup_ramp > 0.0 and t - self._t_start < self.startup_ramp:
            u = (t - self._t_start) / self.startup_ramp
            ramp = smoothstep(u)
        group_beta = tuple([r.beta * ramp for _, r in avoid]) if avoid else ()
        split: dict[str, tuple[int, int, float]] = {}
        # during a transition the plan's order holds old ∪ new (the running stack included)
        in_use = self.schedule.running.plan.order if self.schedule.running else self.stack
        for name, sa in self.singularity.items():
            if name in in_use:
                beta = sa.update(self._task_rows_of(name).J, t)
                if sa.active:
                    split[name] = (sa.n_kept, sa.directions, beta)
        run = self.schedule.running
        programs = self.use_programs and not (
            run is not None and run.strategy.solves_itself)
        solved = self._solve_program(t, s, group_beta, split) if programs else None
        if solved is None and programs:
            self.n_program_misses += 1
        if solved is not None:
            qdd, tau, n_qp, n_backend_qp = solved
            ok, status, message = True, HQPStatus.SOLVED, ""
        else:
            qdd, state, n_qp, n_backend_qp = self._solve_cascades(s, group_beta, split)
            ok, status, message = state.ok, state.status, state.message
            tau = self._torque(qdd) if ok else None
        betas = run.plan.betas(s) if run is not None else dict.fromkeys(self.stack, 1.0)
        if self.avoidance:  # a source's β: its largest row's (0 without rows)
            self.avoid.source_betas(ramp, betas)
        for name, sa in self.singularity.items():
            betas[self._singular_keys[name]] = sa.beta
        if tau is None:
            why = message if not ok else "non-finite solution"
            out = self._fault(t, t0, why, status=status if not ok else HQPStatus.NUMERICAL)
            out.n_qp, out.n_backend_qp, out.betas = n_qp, n_backend_qp, betas
            return out
        fallback = False
        # the model's copies of q, q̇, and this tick's own τ array
        self.fallback.good(t, robot.q, robot.qd, tau, self.events)
        tasks = self.tasks
        errors = {}
        for name in self._task_rows:
            errors[name] = tasks[name].error_norm
        for name in self._written:
            errors[name] = tasks[name].error_norm
        dmin = self.avoid.min_distance()
        out = ControlOutput(tau=tau, qdd=qdd, status=status, n_qp=n_qp,
                            n_backend_qp=n_backend_qp, solve_time=time.perf_counter() - t0,
                            stack=self.stack, betas=betas, errors=errors,
                            in_transition=run is not None, fallback=fallback, message=message,
                            min_obstacle_distance=dmin,
                            avoidance_rows=self.avoid.keys if avoid else ())
        if self.priority is not None and run is not None:  # after the clock: a diagnostic
            self.priority.measure(t, run.plan, qdd, lambda name: self._level(Entry(name)),
                                  self._hard(), self.avoid.level(robot.n) if avoid else None,
                                  self.hqp)
        return out


def _describe(old: tuple[str, ...], new: tuple[str, ...]) -> str:
    return f"{' < '.join(old)} -> {' < '.join(new)}"


__all__ = ["Controller", "ControlOutput", "ControllerFault", "ReferenceUse", "TransitionRequest"]
