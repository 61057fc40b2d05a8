"""The model-dependent checks of a scenario (names of tasks, joints, sites, geoms and bodies, the
stack through every event, joint limits, obstacles clear of the arm at the start), run after
the schema; they also fill the scenario's derived data (model path, q0, joint indices).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hqp_bench.control import stack_edits
from hqp_bench.io.files import InputFileError, check_input_file
from hqp_bench.limits.avoidance import AVOIDANCE_KINDS, AvoidanceContext
from hqp_bench.robots import ROBOTS, robot_of_model
from hqp_bench.robots.description import mjcf_model_name
from hqp_bench.scenario.errors import ScenarioError, StrategyNotApplicable, format_key
from hqp_bench.scenario.mjcf import _compile, _moving_geoms, _names, _resolve_model
from hqp_bench.scenario.placement import _Context
from hqp_bench.scenario.schema import EVENT_KINDS, Scenario
from hqp_bench.spec_base import SpecProblem
from hqp_bench.spec_base import show as _show
from hqp_bench.spec_base import unknown as _unknown
from hqp_bench.tasks.registry import ModelFacts

_EPS = 1e-9  # s, tolerance of the event overlap test
PLANT_DT = 0.0005  # s: the plant's 2 kHz tick, the only timestep a model may have


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}°"


class _Checker:
    """Checks that need the model or several keys at once; fills the scenario's derived data."""

    def __init__(self, sc: Scenario, data: dict, ctx: _Context, base_dir: Path) -> None:
        self.sc, self.data, self.ctx, self.base_dir = sc, data, ctx, base_dir

    def fail(self, *path: Any, reason: str) -> ScenarioError:
        return self.ctx.error(tuple(path), reason)

    def run(self) -> None:
        sc = self.sc
        m = self.model()
        self.m = m
        self.joint_names = _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
        sc._joint_index = {n: int(m.jnt_qposadr[j]) for j, n in enumerate(self.joint_names) if n}
        self.q_lo = m.jnt_range[:, 0].copy()
        self.q_hi = m.jnt_range[:, 1].copy()
        self.limited = m.jnt_limited.astype(bool)
        self.facts = ModelFacts.of(m)
        self.tasks()
        self.stack_and_events()
        self.avoidance()
        self.plant()
        self.initial()
        self.obstacles()

    # ------------------------------------------------------------ model
    def model(self) -> mujoco.MjModel:
        sc = self.sc
        path = _resolve_model(sc.model, self.base_dir)
        sc._model_path = path
        try:  # a FIFO would block MuJoCo's read, /dev/zero never end, a directory is no file
            check_input_file(path, "model file")
        except FileNotFoundError:
            raise self.fail("model", reason=f"model file {path} does not exist "
                            f"(use 'panda' or a path relative to the scenario file)") from None
        except InputFileError as exc:
            raise self.fail("model", reason=str(exc).replace(f"{path}: the model file",
                                                             f"model file {path}")) from None
        try:
            m = mujoco.MjSpec.from_file(str(path)).compile()
        except Exception as exc:  # mujoco reports parse and compile errors as ValueError
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise self.fail("model", reason=f"model file {path} does not load: {first}") from None
        ts = float(m.opt.timestep)
        if not (math.isfinite(ts) and abs(ts - PLANT_DT) <= 1e-12):
            raise self.fail("model", reason=f"model file {path} has timestep {ts:g} s; the plant "
                            f"runs at 2 kHz, so <option timestep=\"{PLANT_DT:g}\"/> "
                            "(the controller's tick, the recording's dt and the real-time "
                            "deadline are all 0.5 ms)")
        if m.nq != m.nv or m.nu != m.nv or m.nv == 0:
            raise self.fail("model", reason=f"model file {path} is not a fixed-base arm with one motor "
                            f"per hinge/slide joint (nq={m.nq}, nv={m.nv}, nu={m.nu})")
        geoms = set(_names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom))
        seen: dict[str, int] = {}
        for i, ob in enumerate(sc.obstacles):
            if ob.name in geoms:
                raise self.fail("obstacles", i, "name",
                                reason=f"{ob.name!r} is already a geom of the model")
            if ob.name in seen:
                raise self.fail("obstacles", i, "name",
                                reason=f"duplicate obstacle name {ob.name!r} (also obstacles[{seen[ob.name]}])")
            seen[ob.name] = i
            if ob.type in ("capsule", "cylinder") and np.allclose(ob.from_, ob.to, atol=1e-9, rtol=0):
                raise self.fail("obstacles", i, "to", reason="must differ from 'from' (zero length)")
        if sc.obstacles:
            try:
                m = _compile(path, sc.obstacles)
            except Exception as exc:
                raise self.fail("obstacles", reason=f"the model does not compile with the obstacles: "
                                f"{str(exc).strip().splitlines()[0] if str(exc).strip() else exc}") from None
        return m

    # ------------------------------------------------------------ tasks
    def tasks(self) -> None:
        """Names, then each task type's own model-dependent checks (its spec's ``shape``)."""
        sc = self.sc
        seen: dict[str, int] = {}
        self.dims: dict[str, int] = {}
        for i, t in enumerate(sc.tasks):
            if t.name in seen:
                raise self.fail("tasks", i, "name",
                                reason=f"duplicate task name {t.name!r} (also tasks[{seen[t.name]}])")
            seen[t.name] = i
            try:
                shape = t.shape(self.facts)
            except SpecProblem as p:
                raise self.fail("tasks", i, *p.path, reason=p.reason) from None
            self.dims[t.name] = shape.dim
            for gname in ("kp", "kd"):
                g = getattr(t, gname)
                if isinstance(g, list) and len(g) not in (1, shape.gain_dim):
                    raise self.fail("tasks", i, gname,
                                    reason=f"needs one value or {shape.gain_dim} values (got {len(g)})")
            self.trajectory(i, t, shape.trajectory_dim)
            if shape.target_joints is not None:
                self.target(i, t, shape.target_joints)

    def trajectory(self, i: int, t: Any, dim: int) -> None:
        tr = t.trajectory
        if t.trajectories is not None and tr.type not in t.trajectories:
            raise self.fail("tasks", i, "trajectory", "type", reason=f"{t.type} tasks follow "
                            f"{', '.join(t.trajectories)} trajectories (got {_show(tr.type)})")
        try:
            tr.check(dim, angular=t.angular, task=t.name, task_type=t.type)
        except SpecProblem as p:
            raise self.fail("tasks", i, "trajectory", *p.path, reason=p.reason) from None

    def target(self, i: int, t: Any, idx: tuple[int, ...]) -> None:
        if t.target is not None and t.target_deg is not None:
            raise self.fail("tasks", i, "target_deg", reason="give target or target_deg, not both")
        key = "target" if t.target is not None else "target_deg" if t.target_deg is not None else None
        if key is None:
            return
        vals = getattr(t, key)
        if len(vals) != len(idx):
            raise self.fail("tasks", i, key, reason=f"needs {len(idx)} value(s) (got {len(vals)})")
        for k, (j, x) in enumerate(zip(idx, vals)):
            q = math.radians(x) if key == "target_deg" else x
            if self.limited[j] and not self.q_lo[j] <= q <= self.q_hi[j]:
                raise self.fail("tasks", i, key, k, reason=f"{self.joint_names[j]} = {_deg(q)} is outside "
                                f"its range [{_deg(self.q_lo[j])}, {_deg(self.q_hi[j])}]")

    # ------------------------------------------------------------ stack and events
    def check_stack(self, stack: list[str], *path: Any) -> None:
        known = [t.name for t in self.sc.tasks]
        seen: dict[str, int] = {}
        for k, name in enumerate(stack):
            if name not in known:
                raise self.fail(*path, k, reason=_unknown("task", name, known).replace("the model has", "tasks"))
            if name in seen:
                raise self.fail(*path, k, reason=f"task {name!r} appears twice (also {format_key(path)}[{seen[name]}])")
            seen[name] = k

    def stack_and_events(self) -> None:
        sc = self.sc
        known = [t.name for t in sc.tasks]
        self.check_stack(sc.stack, "stack")
        cur = list(sc.stack)
        prev_t, prev_end, prev_i = -math.inf, -math.inf, -1
        for i, ev in enumerate(sc.events):
            base = ("events", i)
            kinds = [k for k in EVENT_KINDS if getattr(ev, k) is not None]
            if not kinds:
                raise self.fail(*base, reason=f"needs one of {', '.join(EVENT_KINDS)}")
            if len(kinds) > 1:
                raise self.fail(*base, kinds[1], reason=f"one change per event: {kinds[0]!r} and "
                                f"{kinds[1]!r} are both given")
            kind = kinds[0]
            if ev.level is not None and kind != "insert":
                raise self.fail(*base, "level", reason="'level' goes with 'insert' only")
            if ev.with_ is not None and kind != "replace":
                raise self.fail(*base, "with", reason="'with' goes with 'replace' only")
            if kind == "replace" and ev.with_ is None:
                raise self.fail(*base, "with", reason="required key is missing (the task that replaces "
                                f"{ev.replace!r})")
            strategy = ev.strategy or sc.controller.strategy
            if ev.duration <= 0 and strategy != "abrupt":
                raise self.fail(*base, "duration", reason=f"must be > 0 for a {strategy} transition "
                                f"(got {_show(ev.duration)}); only strategy abrupt allows 0")
            if ev.t < prev_t:
                raise self.fail(*base, "t", reason=f"events must be in time order (t {ev.t:g} < "
                                f"t {prev_t:g} of events[{prev_i}])")
            if ev.t < prev_end - _EPS:
                raise self.fail(*base, "t", reason=f"overlaps events[{prev_i}] ({prev_t:g} s to "
                                f"{prev_end:g} s): the controller runs one transition at a time, "
                                f"so start at {prev_end:g} s or later")
            prev_t, prev_end, prev_i = ev.t, ev.t + ev.duration, i
            at = f"at t={ev.t:g} s the stack is [{', '.join(cur)}]"
            if kind == "stack":
                self.check_stack(ev.stack, *base, "stack")
                if list(ev.stack) == cur:
                    raise self.fail(*base, "stack", reason=f"changes nothing: {at}")
                new = list(ev.stack)
            else:
                try:
                    new = stack_edits.apply(kind, cur, ev.edit_args, known=known)
                except stack_edits.StackEditError as e:
                    raise self.fail(*base, *e.key, reason=e.reason + (f": {at}" if e.about_stack
                                                                      else "")) from None
            self.strategy_applies(i, ev, strategy, cur, new)
            cur = new

    def strategy_applies(self, i: int, ev: Any, strategy: str, old: list[str],
                         new: list[str]) -> None:
        """The event's strategy can carry out ``old -> new`` with this scenario's avoidance
        (the controller asks the same at the request: :class:`StackFacts`)."""
        from hqp_bench.transition.strategies import StackFacts, strategy as strategy_named

        sc = self.sc
        inequality, split = [], []
        for key, kind in AVOIDANCE_KINDS.items():
            spec = getattr(sc.avoidance, key)
            if spec is None or not spec.enabled:
                continue
            if kind.slot == "split":
                split.append(getattr(spec, "task", None) or key)
            else:
                inequality.append(key)
        why = strategy_named(strategy).applicable(tuple(old), tuple(new),
                                                  StackFacts(tuple(inequality), tuple(split)))
        if why:
            key = ("events", i, "strategy") if ev.strategy else ("controller", "strategy")
            err = self.fail(*key, reason=f"strategy {strategy!r} is not applicable to events[{i}]: "
                            f"{why}")
            raise StrategyNotApplicable(err.path, err.key, err.line, err.reason, err.override)

    # ------------------------------------------------------------ avoidance
    def avoidance(self) -> None:
        """Each registered avoidance kind's own checks (its spec's ``check``)."""
        sc = self.sc
        ctx = AvoidanceContext(self.m, self.facts, sc.tasks, sc.obstacle_names)
        for key in AVOIDANCE_KINDS:
            spec = getattr(sc.avoidance, key)
            if spec is None:
                continue
            try:
                spec.check(ctx)
            except SpecProblem as p:
                raise self.fail("avoidance", key, *p.path, reason=p.reason) from None
        jl = sc.avoidance.joint_limits
        self.soft = jl.soft_limits(ctx) if jl is not None and jl.enabled else None

    def plant(self) -> None:
        m = self.m
        robot = robot_of_model(m)
        name = mjcf_model_name(m)
        if self.sc.plant.friction and (robot is None or robot.friction is None):
            raise self.fail("plant", "friction", reason=f"the model {name!r} has no identified "
                            "joint friction (robots with one: "
                            f"{', '.join(r for r, d in ROBOTS.items() if d.friction) or 'none'})")
        try:
            self.sc._drive_limits = self.sc.drives.limits(
                robot, name, m.nv, tuple(float(x) for x in np.abs(m.actuator_ctrlrange[:, 1])))
        except SpecProblem as p:
            raise self.fail("drives", *p.path, reason=p.reason) from None
        bodies = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
        for i, push in enumerate(self.sc.plant.pushes):
            if push.body not in bodies or push.body == "world":
                raise self.fail("plant", "pushes", i, "body",
                                reason=_unknown("body", push.body, [b for b in bodies if b != "world"]))

    # ------------------------------------------------------------ initial configuration
    def initial(self) -> None:
        sc, m = self.sc, self.m
        ini = sc.initial
        given = [k for k in ("keyframe", "q", "q_deg") if getattr(ini, k) is not None]
        if not given:
            raise self.fail("initial", reason="needs one of keyframe, q (rad), q_deg (degrees)")
        if len(given) > 1:
            raise self.fail("initial", given[1], reason=f"give one of keyframe, q, q_deg "
                            f"({given[0]!r} is given too)")
        key = given[0]
        if key == "keyframe":
            keys = _names(m, mujoco.mjtObj.mjOBJ_KEY, m.nkey)
            if ini.keyframe not in keys:
                raise self.fail("initial", "keyframe", reason=_unknown("keyframe", ini.keyframe, keys))
            q = m.key_qpos[keys.index(ini.keyframe)].copy()
        else:
            vals = getattr(ini, key)
            if len(vals) != m.nq:
                raise self.fail("initial", key, reason=f"needs {m.nq} values (got {len(vals)})")
            q = np.radians(vals) if key == "q_deg" else np.asarray(vals, dtype=float)
        for j in range(m.nq):
            if self.limited[j] and not self.q_lo[j] <= q[j] <= self.q_hi[j]:
                raise self.fail("initial", key, j, reason=f"{self.joint_names[j]} = {_deg(q[j])} is outside "
                                f"its range [{_deg(self.q_lo[j])}, {_deg(self.q_hi[j])}]")
            if self.soft is not None:
                lo, hi = self.soft
                if not lo[j] <= q[j] <= hi[j]:
                    raise self.fail("initial", key, j, reason=f"{self.joint_names[j]} = {_deg(q[j])} is "
                                    f"outside its soft limits [{_deg(lo[j])}, {_deg(hi[j])}] "
                                    "(avoidance.joint_limits)")
        sc._q0 = q

    def obstacles(self) -> None:
        sc, m = self.sc, self.m
        if not sc.obstacles:
            return
        d = mujoco.MjData(m)
        d.qpos[:] = sc._q0
        mujoco.mj_forward(m, d)
        geoms = _names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom)
        arm = _moving_geoms(m)
        fromto = np.zeros(6)
        for i, ob in enumerate(sc.obstacles):
            g_ob = geoms.index(ob.name)
            worst = (math.inf, "")
            for g in arm:
                dist = mujoco.mj_geomDistance(m, d, g, g_ob, 0.01, fromto)
                if dist < worst[0]:
                    worst = (dist, geoms[g])
            if worst[0] <= 0.0:
                raise self.fail("obstacles", i, reason=f"obstacle {ob.name!r} intersects the arm geom "
                                f"{worst[1]!r} at the initial configuration (distance {worst[0]:.3f} m)")
