"""Viewing runs in Rerun: one recording with every run overlaid, made for judging torque
continuity, with a blueprint and a 3D arm.

:func:`build_recording` turns ``(label, Trace)`` pairs into a Rerun recording, logging each
per-tick series in bulk with ``rr.send_columns`` on the ``sim_time`` timeline (a duration, s);
:func:`view_main` is the ``hqp-bench view`` command (MCAP files in, viewer or ``.rrd`` out).
:class:`RunLogger` logs one run (whole, or batch by batch for the live stream of
:mod:`hqp_bench.viz.live`); :func:`blueprint` is the one layout of both.

Entity paths, per run ``runs/<label>/``::

    continuity/max_abs_dtau    max_i |τ_i(k) - τ_i(k-1)| per tick [N m] (the worst step)
    continuity/torque_rate     the same over dt [N m/s]; .../torque_rate_limit: 1,000 N m/s
    continuity/<event kind>    ▶ ◀ ▲ ▼ markers at transition starts/ends, task insertions/removals
    torque/joint<i>            commanded τ_i [N m]
    torque_change/joint<i>     per-tick Δτ_i [N m]
    activation/<task>          β of each task (only while the task is in use)
    task_error/<task>          task-error norm
    in_transition              1 while a stack transition runs, else 0
    joints/q<i>                q_i [rad], with joints/q<i>/hard_min|hard_max (model limits) and
                               joints/q<i>/soft_min|soft_max (from meta or the scenario YAML)
    manipulability, obstacle_distance, ee_error, controller_time [ms]
    events                     TextLog of the controller events at their times
    arm/<body>                 Transform3D of each arm body (forward kinematics of q, ~60 Hz),
    arm/<body>/geoms           its collision geoms (solid for the first run, ghosts after)
    obstacles/<name>           model geoms that are not part of the arm, and the obstacles of
                               meta["obstacles"] or of the scenario YAML in meta["scenario"]
    ee_path, ee_target_path    LineStrips3D of the EE and target paths
    ee_target, ee_frame        the EE target and the EE pose as frames (recorded orientation)

The blueprint: the 3D arm(s) and one events table per run on the left; tabs on the right,
"Torque continuity" first, then τ and Δτ per joint (runs overlaid), tasks, joints,
diagnostics. One colour per run, named in the view titles; views without data left out.
"""

from __future__ import annotations

import re
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hqp_bench.signals.registry import SIGNALS
from hqp_bench.signals.trace import Trace

__all__ = ["build_recording", "view_main", "entity_label", "blueprint", "run_info", "RunInfo",
           "RunLogger", "VIEW_HZ", "PANDA_TORQUE_RATE_LIMIT", "diagnostic_views"]

VIEW_HZ = 60.0  # rate of the 3D poses in `hqp-bench view`
TIMELINE = "sim_time"
PANDA_TORQUE_RATE_LIMIT = 1000.0  # N m/s per joint: Franka's documented limit on dτ/dt
EYE_POSITION, EYE_TARGET = [1.35, -0.35, 0.95], [0.25, 0.15, 0.42]  # 3-D camera with obstacles
MARKED_EVENTS = ("transition_start", "transition_end", "task_inserted", "task_removed")
RATE_AXIS_MAX = 1.5 * PANDA_TORQUE_RATE_LIMIT  # the rate plot shows the limit and what is under it

# One clearly different colour per run on the viewer's dark background, named in view titles
# (twelve: `make run`'s ten runs and two more without a repeat).
RUN_COLORS: list[tuple[tuple[int, int, int], str]] = [
    ((70, 150, 255), "blue"), ((255, 140, 20), "orange"), ((60, 200, 90), "green"),
    ((235, 80, 200), "magenta"), ((230, 220, 60), "yellow"), ((60, 220, 220), "cyan"),
    ((240, 70, 70), "red"), ((170, 120, 255), "violet"), ((160, 230, 120), "lime"),
    ((255, 170, 190), "pink"), ((190, 150, 100), "tan"), ((235, 235, 235), "white")]
COLOR_KEY_MAX = 4  # view titles name the runs' colours up to this many runs; beyond: the key view
CONTROLLER_BUDGET_MS = 0.5  # the 2 kHz tick's budget, a line in the controller-time plot
CONTROLLER_AXIS_MS = 2 * CONTROLLER_BUDGET_MS  # host stalls above this leave the plot

EE_ERROR = "ee_error"  # |EE position - EE target|: a diagnostic derived from two signals


def diagnostic_views() -> dict[str, str]:
    """Per-run diagnostics (entity under the run's path -> view title; a view only with data):
    every registered signal with a ``plot`` (:mod:`hqp_bench.signals.registry`), then the EE
    position error."""
    out = {sig.plot.entity: sig.plot.title for sig in SIGNALS.values() if sig.plot is not None}
    out[EE_ERROR] = "EE position error [m]"
    return out


def diagnostic_values(tr: Trace, rows: Any) -> dict[str, tuple[np.ndarray, str | None]]:
    """Entity -> (values at ``rows``, Rerun aggregation policy) of every diagnostic view."""
    out: dict[str, tuple[np.ndarray, str | None]] = {}
    for sig in SIGNALS.values():
        if sig.plot is not None:
            out[sig.plot.entity] = (getattr(tr, sig.name)[rows] * sig.plot.scale, sig.plot.policy)
    out[EE_ERROR] = (np.linalg.norm(tr.ee_pos[rows] - tr.ee_target[rows], axis=1), None)
    return out


def entity_label(label: str) -> str:
    """A run label usable as one entity-path part (letters, digits, ``_-.``)."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(label)).strip("_")
    return out or "run"


# --------------------------------------------------------------------------- model geometry
def _resolve_model(meta: dict, model_path: str | Path | None) -> Path:
    from hqp_bench.model.robot import DEFAULT_MODEL

    if model_path is not None:
        return Path(model_path)
    mp = meta.get("model_path") if isinstance(meta, dict) else None
    if not mp:
        model = _scenario(meta).get("model")
        if isinstance(model, str) and (DEFAULT_MODEL.parent / f"{model}.xml").is_file():
            return DEFAULT_MODEL.parent / f"{model}.xml"
        return DEFAULT_MODEL
    p = Path(str(mp))
    if p.is_absolute():
        return p
    from hqp_bench.resources import models_dir

    if p.parts[:1] == ("models",):  # a shipped model, as the runner records it
        return models_dir().joinpath(*p.parts[1:])
    return p


class _ArmGeometry:
    """Bodies and geoms of a MuJoCo model split into the arm and the obstacles."""

    def __init__(self, path: Path) -> None:
        import mujoco

        from hqp_bench.model.robot import load_model

        self.model = m = load_model(path)
        self.data = mujoco.MjData(m)
        self._mj = mujoco
        # Arm: the subtree (below the world) that holds the joints.
        jbodies = {int(m.jnt_bodyid[j]) for j in range(m.njnt)}
        roots = {int(m.body_rootid[b]) for b in jbodies}
        self.arm_bodies = [b for b in range(1, m.nbody) if int(m.body_rootid[b]) in roots]
        arm = set(self.arm_bodies)
        self.body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
                           for b in range(m.nbody)]
        self.arm_geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in arm]
        self.obstacle_geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) not in arm
                               and int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)]
        self.joint_qpos = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j): int(m.jnt_qposadr[j])
                           for j in range(m.njnt)}

    def qpos_index(self, joint_names: Sequence[str]) -> np.ndarray | None:
        if all(n in self.joint_qpos for n in joint_names):
            return np.array([self.joint_qpos[n] for n in joint_names])
        if len(joint_names) == self.model.nq:
            return np.arange(self.model.nq)
        return None

    def poses(self, q: np.ndarray, qidx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (K, B, 3) and quaternions xyzw (K, B, 4) of the arm bodies."""
        m, d, mj = self.model, self.data, self._mj
        B = self.arm_bodies
        pos = np.empty((len(q), len(B), 3))
        quat = np.empty((len(q), len(B), 4))
        d.qpos[:] = m.qpos0
        for k, qk in enumerate(q):
            d.qpos[qidx] = qk
            mj.mj_kinematics(m, d)
            pos[k] = d.xpos[B]
            quat[k] = d.xquat[B][:, [1, 2, 3, 0]]
        return pos, quat

    def geom_specs(self, geoms: Sequence[int], world: bool) -> dict[str, dict[str, np.ndarray]]:
        """Rerun parameters of ``geoms``, grouped by archetype (``capsules``, ``cylinders``,
        ``ellipsoids``, ``boxes``), in their body frame (or the world frame at qpos0 if
        ``world``). Quaternions are x, y, z, w; Rerun capsules start at the translation and
        extend along +z, so a MuJoCo capsule (centred, half-length size[1]) is shifted."""
        m, d, mj = self.model, self.data, self._mj
        if world:
            d.qpos[:] = m.qpos0
            mj.mj_kinematics(m, d)
        specs: dict[str, dict[str, list]] = {
            "capsules": {"lengths": [], "radii": [], "translations": [], "quaternions": []},
            "cylinders": {"lengths": [], "radii": [], "centers": [], "quaternions": []},
            "ellipsoids": {"half_sizes": [], "centers": [], "quaternions": []},
            "boxes": {"half_sizes": [], "centers": [], "quaternions": []},
        }
        T = mj.mjtGeom
        for g in geoms:
            if world:
                p = d.geom_xpos[g].copy()
                R = d.geom_xmat[g].reshape(3, 3).copy()
                qw = np.empty(4)
                mj.mju_mat2Quat(qw, d.geom_xmat[g].copy())
            else:
                p = m.geom_pos[g].copy()
                qw = m.geom_quat[g].copy()
                R9 = np.empty(9)
                mj.mju_quat2Mat(R9, qw)
                R = R9.reshape(3, 3)
            qxyzw = [qw[1], qw[2], qw[3], qw[0]]
            size = m.geom_size[g]
            t = int(m.geom_type[g])
            if t == int(T.mjGEOM_CAPSULE):
                c = specs["capsules"]
                c["lengths"].append(2 * size[1])
                c["radii"].append(size[0])
                c["translations"].append(p - R[:, 2] * size[1])
                c["quaternions"].append(qxyzw)
            elif t == int(T.mjGEOM_CYLINDER):
                c = specs["cylinders"]
                c["lengths"].append(2 * size[1])
                c["radii"].append(size[0])
                c["centers"].append(p)
                c["quaternions"].append(qxyzw)
            elif t in (int(T.mjGEOM_SPHERE), int(T.mjGEOM_ELLIPSOID)):
                c = specs["ellipsoids"]
                c["half_sizes"].append([size[0]] * 3 if t == int(T.mjGEOM_SPHERE) else size[:3])
                c["centers"].append(p)
                c["quaternions"].append(qxyzw)
            elif t in (int(T.mjGEOM_BOX), int(T.mjGEOM_MESH)):
                c = specs["boxes"]
                if t == int(T.mjGEOM_BOX):
                    c["half_sizes"].append(size[:3])
                    c["centers"].append(p)
                else:  # a mesh: its bounding box in the geom frame
                    aabb = m.geom_aabb[g]
                    c["half_sizes"].append(aabb[3:])
                    c["centers"].append(p + R @ aabb[:3])
                c["quaternions"].append(qxyzw)
        return {kind: {k: np.asarray(v, dtype=float) for k, v in fields.items()}
                for kind, fields in specs.items() if fields["quaternions"]}

    def geom_archetypes(self, geoms: Sequence[int], world: bool, color: list[int],
                        fill: str = "solid") -> list[tuple[str, Any]]:
        """Rerun archetypes of ``geoms``; ``fill``: a FillMode name (``solid``, or
        ``densewireframe`` for a ghost)."""
        import rerun as rr

        cls = {"capsules": rr.Capsules3D, "cylinders": rr.Cylinders3D,
               "ellipsoids": rr.Ellipsoids3D, "boxes": rr.Boxes3D}
        return [(kind, cls[kind](**fields, colors=[color], fill_mode=fill))
                for kind, fields in self.geom_specs(geoms, world).items()]


def _scenario(meta: dict) -> dict:
    """The run's scenario as a dict: ``meta["scenario"]`` (YAML text or a dict), else {}."""
    sc = meta.get("scenario") if isinstance(meta, dict) else None
    if isinstance(sc, dict):
        return sc
    if isinstance(sc, str):
        try:
            import yaml

            out = yaml.safe_load(sc)
        except Exception:  # noqa: BLE001 - an unreadable scenario only loses its extras
            return {}
        return out if isinstance(out, dict) else {}
    return {}


def _color(rgba: Any, default: list[int]) -> list[int]:
    try:
        c = [float(x) for x in rgba]
        if len(c) in (3, 4) and all(0.0 <= x <= 1.0 for x in c):
            return [int(round(255 * x)) for x in c] + ([] if len(c) == 4 else [255])
    except (TypeError, ValueError):
        pass
    return default


def _meta_obstacles(meta: dict, color: list[int],
                    skip: set[str] = frozenset()) -> list[tuple[str, Any]]:
    """Obstacles listed in ``meta["obstacles"]``, else in the scenario's ``obstacles``, in the
    scenario's format: ``{name, type: sphere, pos, radius}``, ``{name, type: capsule|cylinder,
    from, to, radius}``, ``{name, type: box, pos, size (half extents), euler_deg}``, optional
    ``rgba`` (0..1). Names in ``skip`` (already drawn from the model) are left out."""
    import mujoco
    import rerun as rr

    items = meta.get("obstacles") if isinstance(meta, dict) else None
    if not isinstance(items, list) or not any(isinstance(ob, dict) for ob in items):
        items = _scenario(meta).get("obstacles")  # (a run's meta lists only their names)
    if not isinstance(items, list):
        return []
    out = []
    for k, ob in enumerate(items):
        if not isinstance(ob, dict):
            continue
        try:
            name = entity_label(str(ob.get("name", f"obstacle{k}")))
            if name in skip:
                continue
            kind = str(ob.get("type", "sphere")).lower()
            c = _color(ob.get("rgba"), color)
            r = float(np.atleast_1d(ob.get("radius", ob.get("size", 0.05)))[0])
            if kind == "sphere":
                pos = np.asarray(ob["pos"], dtype=float)
                out.append((name, rr.Ellipsoids3D(half_sizes=[[r] * 3], centers=[pos],
                                                  colors=[c], fill_mode="solid")))
            elif kind == "box":
                pos = np.asarray(ob["pos"], dtype=float)
                hs = np.asarray(ob["size"], dtype=float).reshape(3)
                q = np.array([1.0, 0.0, 0.0, 0.0])
                mujoco.mju_euler2Quat(q, np.radians(np.asarray(ob.get("euler_deg", [0, 0, 0]),
                                                               dtype=float)), "xyz")
                out.append((name, rr.Boxes3D(half_sizes=[hs], centers=[pos],
                                             quaternions=[[q[1], q[2], q[3], q[0]]],
                                             colors=[c], fill_mode="solid")))
            elif kind in ("capsule", "cylinder"):
                if "fromto" in ob:
                    a, b = np.asarray(ob["fromto"], dtype=float).reshape(2, 3)
                else:
                    a = np.asarray(ob.get("from", ob.get("from_")), dtype=float).reshape(3)
                    b = np.asarray(ob["to"], dtype=float).reshape(3)
                length = float(np.linalg.norm(b - a))
                if kind == "capsule":
                    out.append((name, rr.Capsules3D(lengths=[length], radii=[r],
                                                    translations=[a],
                                                    quaternions=[_quat_z_to(b - a)],
                                                    colors=[c], fill_mode="solid")))
                else:
                    out.append((name, rr.Cylinders3D(lengths=[length], radii=[r],
                                                     centers=[(a + b) / 2],
                                                     quaternions=[_quat_z_to(b - a)],
                                                     colors=[c], fill_mode="solid")))
        except (KeyError, TypeError, ValueError):
            continue
    return out


def _quat_z_to(v: np.ndarray) -> list[float]:
    """xyzw quaternion rotating +z onto direction v."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n == 0:
        return [0.0, 0.0, 0.0, 1.0]
    v = v / n
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ v)
    if c < -1 + 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    axis = np.cross(z, v)
    q = np.array([*axis, 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def _soft_limits(meta: dict, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """Soft joint limits (rad; NaN for a joint without one), from ``meta`` keys
    ``soft_limits`` / ``joint_soft_limits`` / ``q_soft_limits`` (a dict with q_min/q_max,
    lower/upper or min/max lists, a list of [lo, hi] pairs, the pair of rows (q_min, q_max),
    or {joint name: [lo, hi]}), else
    from the scenario's ``avoidance.joint_limits.soft_limits_deg`` ({joint: [lo, hi]} in deg)."""
    n = len(joint_names)
    if not isinstance(meta, dict):
        return None

    def by_name(d: dict, scale: float) -> tuple[np.ndarray, np.ndarray] | None:
        lo, hi = np.full(n, np.nan), np.full(n, np.nan)
        hit = False
        for j, name in enumerate(joint_names):
            if name in d:
                a, b = (float(x) * scale for x in d[name])
                lo[j], hi[j] = a, b
                hit = True
        return (lo, hi) if hit else None

    for key in ("soft_limits", "joint_soft_limits", "q_soft_limits"):
        v = meta.get(key)
        if v is None:
            continue
        try:
            if isinstance(v, dict):
                for lo_k, hi_k in (("q_min", "q_max"), ("lower", "upper"), ("min", "max")):
                    if lo_k in v and hi_k in v:
                        lo, hi = np.asarray(v[lo_k], float), np.asarray(v[hi_k], float)
                        break
                else:
                    res = by_name(v, 1.0)
                    if res is not None:
                        return res
                    continue
            else:
                arr = np.asarray(v, dtype=float)
                if arr.shape == (2, n) and n != 2:  # (q_min, q_max) rows
                    lo, hi = arr[0], arr[1]
                else:  # [lo, hi] per joint
                    arr = arr.reshape(-1, 2)
                    lo, hi = arr[:, 0], arr[:, 1]
            if lo.shape == (n,) and hi.shape == (n,):
                return lo, hi
        except (TypeError, ValueError):
            continue
    try:
        jl = _scenario(meta).get("avoidance", {}).get("joint_limits") or {}
        if jl.get("enabled", True) and isinstance(jl.get("soft_limits_deg"), dict):
            return by_name(jl["soft_limits_deg"], np.pi / 180.0)
    except (AttributeError, TypeError, ValueError):
        pass
    return None


# --------------------------------------------------------------------------- runs and the blueprint
@dataclass
class RunInfo:
    """What the blueprint needs to know of one run: label, position among the runs shown (its
    colour; run 0 is the solid arm, later runs are ghosts), joints, the tasks and diagnostics
    that have data (views without data for any run shown are left out)."""

    label: str
    index: int
    n_joints: int
    tasks: list[str] = field(default_factory=list)  # task names with data
    signals: list[str] = field(default_factory=list)  # diagnostic_views() keys with data
    scene: str = ""  # the scenario's name: runs of one scenario share a 3-D view
    ghost: bool | None = None  # drawn as a ghost (default: every run after the first)
    max_dtau: float = float("nan")  # the run's largest |Δτ| [N m] (a finished run's)
    q_range: list[tuple[float, float]] = field(default_factory=list)  # per joint, rad

    @property
    def is_ghost(self) -> bool:
        return self.index > 0 if self.ghost is None else self.ghost

    @property
    def base(self) -> str:
        return f"runs/{entity_label(self.label)}"

    @property
    def rgb(self) -> tuple[int, int, int]:
        return RUN_COLORS[self.index % len(RUN_COLORS)][0]

    @property
    def color_name(self) -> str:
        return RUN_COLORS[self.index % len(RUN_COLORS)][1]


def run_info(label: str, index: int, trace: Trace) -> RunInfo:
    """The :class:`RunInfo` of a finished run: tasks and diagnostics with at least one value."""
    N = trace.n_ticks
    tasks = [name for j, name in enumerate(trace.task_names)
             if np.isfinite(trace.beta[:N, j]).any() or np.isfinite(trace.task_error[:N, j]).any()]
    data = diagnostic_values(trace, slice(0, N))
    signals = [k for k in diagnostic_views() if np.isfinite(data[k][0]).any()]
    q = trace.q[:N]
    dtau = np.abs(np.diff(trace.tau[:N], axis=0)) if N > 1 else np.zeros((0, 1))
    with np.errstate(all="ignore"):
        max_dtau = float(np.nanmax(dtau)) if np.isfinite(dtau).any() else float("nan")
        q_range = [(float(np.nanmin(q[:, j])), float(np.nanmax(q[:, j])))
                   if np.isfinite(q[:, j]).any() else (float("nan"), float("nan"))
                   for j in range(q.shape[1])]
    scene = str((trace.meta or {}).get("scenario_name", "")) if isinstance(trace.meta, dict) else ""
    return RunInfo(label, index, trace.q.shape[1], tasks, signals, scene=scene,
                   max_dtau=max_dtau, q_range=q_range)


def _q_axis(infos: Sequence[RunInfo], j: int):
    """The y range of joint j's plot: the runs' own motion with a margin (the model's ±2.9 rad
    limits would flatten it), or None (Rerun's own) without data (the live stream)."""
    import rerun.blueprint as rrb

    spans = [i.q_range[j] for i in infos if len(i.q_range) > j and np.isfinite(i.q_range[j]).all()]
    if not spans:
        return None
    lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
    pad = max(0.15 * (hi - lo), 0.05)
    return rrb.ScalarAxis(range=(lo - pad, hi + pad))


def _title(base: str, infos: Sequence[RunInfo], n_runs: int, peaks: bool = False) -> str:
    """A view title with the colour key of its runs (the plots' legends are hidden: they
    covered data); with one run shown in all, just its label; with more than
    :data:`COLOR_KEY_MAX` runs, none (a title that long is cut: the "Runs" view has the key).
    ``peaks``: each run's largest |Δτ| beside its colour (a small one is hidden under a large
    one in the plot)."""
    if n_runs < 2:
        return f"{base}  —  {infos[0].label}" if infos else base
    def peak(i: RunInfo) -> str:
        return f" {i.max_dtau:.3g}" if peaks and np.isfinite(i.max_dtau) else ""
    if len(infos) > COLOR_KEY_MAX:
        return (f"{base}  —  {len(infos)} runs (colours{', largest |Δτ|' if peaks else ''}: "
                f"the Runs view)")
    return f"{base}  —  " + "  ·  ".join(f"{i.color_name}: {i.label}{peak(i)}" for i in infos)


def color_key(infos: Sequence[RunInfo]) -> str:
    """Markdown of the runs' colours (the "Runs" view of a recording of many runs)."""
    rows = ["| colour | run | scenario | largest \\|Δτ\\| [N m] |", "|---|---|---|---|"]
    rows += [f"| {i.color_name} | {i.label} | {i.scene or '–'} | "
             f"{f'{i.max_dtau:.4g}' if np.isfinite(i.max_dtau) else '–'} |" for i in infos]
    return "\n".join(rows)


def blueprint(infos: Sequence[RunInfo]):
    """The layout of ``hqp-bench view`` and of the live stream (one function for both).

    Left: the 3-D arm(s) over one events table per run. Right, in tabs: **Torque continuity**
    (first: per run the largest |Δτ| over the joints per tick, and the torque rate against the
    Panda's 1,000 N m/s limit, with ▶/◀ markers at transition starts/ends), τ and Δτ per joint
    (runs overlaid), tasks (β, error), joints with limits, diagnostics with data. Every series
    has its run's colour; legends are off and each title names the colours.
    """
    import rerun.blueprint as rrb

    infos = list(infos)
    nolegend = rrb.PlotLegend(visible=False)

    def ts(name: str, rels: Sequence[str], runs: Sequence[RunInfo] | None = None,
           peaks: bool = False, note: str = "", **kw: Any) -> Any:
        """A plot; its title: name, the colour key, then ``note`` (what the cut may lose)."""
        runs = infos if runs is None else runs
        title = _title(name, runs, len(infos), peaks) + (f"   ({note})" if note else "")
        return rrb.TimeSeriesView(name=title, origin="/",
                                  plot_legend=nolegend,
                                  contents=[f"+ {i.base}/{rel}" for i in runs for rel in rels],
                                  **kw)

    continuity = rrb.Vertical(
        ts("Largest |Δτ| per tick [N m]",
           ["continuity/max_abs_dtau"] + [f"continuity/{k}" for k in MARKED_EVENTS],
           peaks=True, note="over the joints; ▶ ◀ transition start, end; ▲ ▼ task inserted, "
           "removed"),
        ts("Torque rate [N m/s]",
           ["continuity/torque_rate", "continuity/torque_rate_limit"]
           + [f"continuity/rate_{k}" for k in MARKED_EVENTS],
           note=f"largest over the joints; grey: Panda limit {PANDA_TORQUE_RATE_LIMIT:,.0f} "
           f"N m/s; steps above it leave the plot",
           axis_y=rrb.ScalarAxis(range=(0.0, RATE_AXIS_MAX))),
        name="Torque continuity",
    )
    nj = max((i.n_joints for i in infos), default=0)
    per_joint = lambda what, unit, rel: rrb.Grid(  # noqa: E731
        *[ts(f"{what} joint{j + 1} [{unit}]", [f"{rel}/joint{j + 1}"]) for j in range(nj)],
        grid_columns=2, name=f"{what} per joint")
    tasks: list[str] = []
    for inf in infos:
        tasks += [t for t in inf.tasks if t not in tasks]
    task_views = []
    for task in tasks:
        runs = [i for i in infos if task in i.tasks]
        te = entity_label(task)
        task_views += [ts(f"β {task}", [f"activation/{te}"], runs),
                       ts(f"task error {task}", [f"task_error/{te}"], runs)]
    tabs = [continuity, per_joint("τ", "N m", "torque"), per_joint("Δτ", "N m", "torque_change")]
    if task_views:
        tabs.append(rrb.Vertical(rrb.Grid(*task_views, grid_columns=2),
                                 ts("In transition (1 while a stack transition runs)",
                                    ["in_transition"]),
                                 row_shares=[6, 1], name="Tasks"))
    if nj:
        tabs.append(rrb.Grid(*[ts(f"q{j + 1} [rad]", [f"joints/q{j + 1}/**"],
                                  note="grey: hard limits, amber: soft; the axis spans the "
                                  "motion", axis_y=_q_axis(infos, j))
                               for j in range(nj)],
                             grid_columns=2, name="Joints"))
    diag = []
    for key, title in diagnostic_views().items():
        runs = [i for i in infos if key in i.signals]
        if not runs:
            continue
        if key == "controller_time":  # the budget in sight, host stalls off the plot
            diag.append(ts(title, [key, f"{key}_budget"], runs,
                           note=f"grey: the {CONTROLLER_BUDGET_MS:g} ms budget; host stalls "
                           f"above {CONTROLLER_AXIS_MS:g} ms leave the plot",
                           axis_y=rrb.ScalarAxis(range=(0.0, CONTROLLER_AXIS_MS))))
        else:
            diag.append(ts(title, [key], runs))
    if diag:
        tabs.append(rrb.Vertical(*diag, name="Diagnostics"))
    spaces = [_space(rrb, runs, scene) for scene, runs in scenes(infos).items()]
    space = spaces[0] if len(spaces) == 1 else rrb.Tabs(*spaces, active_tab=0)
    from rerun.blueprint.encodings import TextLogColumn

    # one events table for every run (one per run squeezed the 3-D view into a strip); each
    # row's text names its run (the entity column would be cut to "/run...")
    columns = rrb.TextLogColumns(text_log_columns=[
        TextLogColumn("entitypath", visible=False), TextLogColumn("loglevel"),
        TextLogColumn("body")])
    events = rrb.TextLogView(name=f"Events — {infos[0].label}" if len(infos) == 1 else
                             "Events (each row: time, run, event)", origin="/",
                             columns=columns, contents=[f"+ {i.base}/events" for i in infos])
    left_views = [space, events]
    if len(infos) > COLOR_KEY_MAX:
        left_views.insert(1, rrb.TextDocumentView(name="Runs", origin="/",
                                                  contents=[f"+ {KEY_ENTITY}"]))
    left = rrb.Vertical(*left_views, row_shares=[3, 1, 1][:len(left_views)])
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Tabs(*tabs, active_tab=0), column_shares=[2, 3]),
        collapse_panels=True,
    )


KEY_ENTITY = "runs_key"  # the colour key of a recording of many runs (a markdown TextDocument)


def scenes(infos: Sequence[RunInfo]) -> dict[str, list[RunInfo]]:
    """The runs grouped by scenario (one 3-D view each: arms of different scenes are not
    overlaid), in the order of their first run; runs without a scenario name form one."""
    out: dict[str, list[RunInfo]] = {}
    for i in infos:
        out.setdefault(i.scene, []).append(i)
    return out


def _space(rrb, infos: Sequence[RunInfo], scene: str):
    """The 3-D view of one scene's runs: the first solid, the others ghosts over it."""
    if not infos:
        return rrb.Spatial3DView(name="Arm", origin="/")
    if len(infos) > 1:
        name = (f"Arm — {infos[0].label} ({infos[0].color_name}, solid)"
                + "".join(f" · {i.label} ({i.color_name} ghost)" for i in infos[1:]))
    else:
        name = f"Arm — {infos[0].label}"
    # With obstacles: arm, obstacles and the EE path in sight, from the front-right and a
    # little above (Rerun's own framing hides them behind the arm); else Rerun's framing.
    eye = rrb.EyeControls3D(kind="orbital", position=EYE_POSITION, look_target=EYE_TARGET,
                            eye_up=[0.0, 0.0, 1.0]) if any(
        "obstacle_distance" in i.signals for i in infos) else None
    return rrb.Spatial3DView(name=name, origin="/", eye_controls=eye,
                             contents=[f"+ {i.base}/{rel}" for i in infos
                                       for rel in ("arm/**", "obstacles/**", "ee_path",
                                                   "ee_target_path", "ee_target/**",
                                                   "ee_frame/**")])


# --------------------------------------------------------------------------- logging
def transition_flag(t: np.ndarray, events: Sequence[Any]) -> np.ndarray:
    """1 at the times of ``t`` inside a stack transition (transition_start .. transition_end
    of ``events``; a transition without its end yet runs to the end of ``t``), else 0."""
    flag = np.zeros(len(t))
    start = None
    for ev in events:
        if ev.kind == "transition_start":
            start = ev.t if start is None else start
        elif ev.kind == "transition_end" and start is not None:
            flag[(t >= start - 1e-12) & (t < ev.t - 1e-12)] = 1.0
            start = None
    if start is not None:
        flag[t >= start - 1e-12] = 1.0
    return flag


def event_text(ev: Any, label: str = "") -> str:
    """An events-table row: its time first (Rerun's time column is cut to a few characters),
    the run's label (the one table holds every run's events; the entity column is cut too),
    then kind and detail. An abrupt transition says it switched at once (its detail names the
    duration the scenario gave, which an abrupt switch does not use)."""
    detail = re.sub(r"\[abrupt, ([^\]]*?) s\]", r"[abrupt: at once, not over the \1 s given]",
                    str(ev.detail or ""))
    return (f"{float(ev.t):8.3f} s  " + (f"{label}  " if label else "") + str(ev.kind)
            + (f": {detail}" if detail else ""))


def _block_peaks(idx: np.ndarray, values: np.ndarray, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``idx`` (ascending tick indexes) of ``values`` (n, k) reduced to one row per block
    of ``every`` ticks (blocks aligned at tick multiples of ``every``): per column the value
    of largest magnitude in the block, at the block's first tick. Spikes survive decimation."""
    if every <= 1 or len(idx) == 0:
        return idx, values
    blk = idx // every
    starts = np.flatnonzero(np.r_[True, blk[1:] != blk[:-1]])
    hi = np.maximum.reduceat(values, starts, axis=0)
    lo = np.minimum.reduceat(values, starts, axis=0)
    return idx[starts], np.where(hi >= -lo, hi, lo)


class RunLogger:
    """Logs one run into a Rerun recording: static parts once (:meth:`start`), per-tick rows
    batch by batch (:meth:`rows`), events as they come (:meth:`events`), paths at the end
    (:meth:`finish`).

    ``hqp-bench view`` logs a finished run in one batch with every plot row
    (``plot_every=1``) and the arm at :data:`VIEW_HZ`; the live stream (:mod:`hqp_bench.viz.live`)
    logs each batch of a running trace with every ``plot_every``-th row (the continuity series
    and Δτ keep each block's largest value, so no torque step is lost) and every
    ``arm_every``-th arm pose. Rows must come in order, each batch after the previous one.
    """

    def __init__(self, rec, info: RunInfo, *, model_path: str | Path | None = None,
                 plot_every: int = 1, arm_every: int | None = None,
                 marker_level: float | None = None) -> None:
        import rerun as rr

        self.rr, self.rec, self.info = rr, rec, info
        self.base = info.base
        self.model_path = model_path
        self.plot_every = max(1, int(plot_every))
        self.arm_every = arm_every
        self.marker_level = marker_level  # height of the ▶/◀ markers in the |Δτ| plot
        self.entities: list[str] = []
        self.warnings: list[str] = []
        self._styled: set[str] = set()
        self._events_done = 0
        self._peak = 0.0  # largest |Δτ| so far (marker height while live)
        self._geom: _ArmGeometry | None = None
        self._qidx: np.ndarray | None = None
        self._limits: list[tuple[str, float, str, list[int]]] = []
        self._arm_done = -1  # last tick whose arm pose was logged

    # ---------------------------------------------------------------- helpers
    @property
    def color(self) -> list[int]:
        return [*self.info.rgb, 255]

    def _series(self, path: str, t: np.ndarray, values: np.ndarray, name: str,
                color: list[int], width: float = 1.5, policy: str | None = None) -> None:
        """A scalar series (NaN rows left out); its style is logged with its first value."""
        rr = self.rr
        values = np.asarray(values, dtype=float)
        ok = np.isfinite(values)
        if not ok.any():
            return
        if not ok.all():
            t, values = t[ok], values[ok]
        if path not in self._styled:
            if self.info.index == 0 and color == self.color:
                width *= 2  # the first run's lines stay visible under the runs drawn over them
            kw = {} if policy is None else {"aggregation_policy": policy}
            rr.log(path, rr.SeriesLines(names=name, colors=[color], widths=width, **kw),
                   static=True, recording=self.rec)
            self._styled.add(path)
            self.entities.append(path)
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=values), recording=self.rec)

    def _points(self, path: str, t: np.ndarray, values: np.ndarray, name: str,
                marker: str) -> None:
        rr = self.rr
        if len(t) == 0:
            return
        if path not in self._styled:
            rr.log(path, rr.SeriesPoints(names=name, colors=[self.color], markers=marker,
                                         marker_sizes=6.0), static=True, recording=self.rec)
            self._styled.add(path)
            self.entities.append(path)
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=values), recording=self.rec)

    # ---------------------------------------------------------------- static parts
    def start(self, tr: Trace, meta: dict | None = None) -> None:
        """Model geometry, obstacles, joint limits and frames: everything not per tick.
        ``meta``: the run's meta (scenario, model, soft limits), default ``tr.meta``."""
        rr, rec, base, label = self.rr, self.rec, self.base, self.info.label
        meta = tr.meta if meta is None else meta
        nj = tr.q.shape[1]
        jnames = list(tr.joint_names) if len(tr.joint_names) == nj else [
            f"joint{i + 1}" for i in range(nj)]
        mpath = _resolve_model(meta, self.model_path)
        try:
            self._geom = _ArmGeometry(mpath)
        except (FileNotFoundError, ValueError) as exc:
            self.warnings.append(f"run {label!r}: no 3D view and no model limits ({exc})")
        grey, amber = [150, 150, 150, 255], [230, 160, 20, 255]
        if self._geom is not None:
            g = self._geom
            self._qidx = g.qpos_index(tr.joint_names)
            if self._qidx is None:
                self.warnings.append(f"run {label!r}: joints {tr.joint_names} do not match the "
                                     f"model {mpath}; no 3D arm")
            else:
                m = g.model
                jid = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
                for i, a in enumerate(self._qidx):
                    j = jid.get(int(a))
                    if j is not None and m.jnt_limited[j]:
                        qp = f"{base}/joints/q{i + 1}"
                        self._limits += [(f"{qp}/hard_min", float(m.jnt_range[j, 0]), "hard limit", grey),
                                         (f"{qp}/hard_max", float(m.jnt_range[j, 1]), "hard limit", grey)]
                ghost = self.info.is_ghost
                arm_color = [*self.info.rgb, 90 if ghost else 230]
                fill = "densewireframe" if ghost else "solid"
                for b in g.arm_bodies:
                    bp = f"{base}/arm/{entity_label(g.body_names[b])}"
                    gs = [k for k in g.arm_geoms if int(g.model.geom_bodyid[k]) == b]
                    for kind, arch in g.geom_archetypes(gs, world=False, color=arm_color,
                                                        fill=fill):
                        rr.log(f"{bp}/geoms/{kind}", arch, static=True, recording=rec)
                for k in g.obstacle_geoms:
                    name = g._mj.mj_id2name(g.model, g._mj.mjtObj.mjOBJ_GEOM, k) or f"geom{k}"
                    for _, arch in g.geom_archetypes([k], world=True, color=[200, 60, 60, 160]):
                        ep = f"{base}/obstacles/{entity_label(name)}"
                        rr.log(ep, arch, static=True, recording=rec)
                        self.entities.append(ep)
        soft = _soft_limits(meta, jnames)
        if soft is not None:
            for i in range(nj):
                if np.isfinite(soft[0][i]):
                    qp = f"{base}/joints/q{i + 1}"
                    self._limits += [(f"{qp}/soft_min", float(soft[0][i]), "soft limit", amber),
                                     (f"{qp}/soft_max", float(soft[1][i]), "soft limit", amber)]
        self._limits.append((f"{base}/continuity/torque_rate_limit", PANDA_TORQUE_RATE_LIMIT,
                             "Panda torque-rate limit [N m/s]", grey))
        self._limits.append((f"{base}/controller_time_budget", CONTROLLER_BUDGET_MS,
                             "controller budget [ms]", grey))
        drawn = {e.rsplit("/", 1)[-1] for e in self.entities if e.startswith(f"{base}/obstacles/")}
        for name, arch in _meta_obstacles(meta, [200, 60, 60, 160], skip=drawn):
            rr.log(f"{base}/obstacles/{name}", arch, static=True, recording=rec)
            self.entities.append(f"{base}/obstacles/{name}")
        green = [40, 200, 40, 255]
        rr.log(f"{base}/ee_target", rr.TransformAxes3D(axis_length=0.08, show_frame=False),
               static=True, recording=rec)
        rr.log(f"{base}/ee_target/point", rr.Points3D([[0.0, 0.0, 0.0]], colors=[green],
                                                       radii=[0.008]),
               static=True, recording=rec)
        rr.log(f"{base}/ee_frame", rr.TransformAxes3D(axis_length=0.05, show_frame=False),
               static=True, recording=rec)
        self._jnames = jnames

    # ---------------------------------------------------------------- per-tick rows
    def rows(self, tr: Trace, a: int, b: int, events: Sequence[Any] = (),
             last: bool = False) -> None:
        """Log ticks ``a .. b-1`` of ``tr`` (``last``: b is the run's end, its final arm pose
        is drawn too). ``events`` (all so far) set the in-transition flag of these rows."""
        if b <= a:
            if last and b > 0:
                self._arm_rows(tr, b, b, last)
            return
        base, label, col, p = self.base, self.info.label, self.color, self.plot_every
        idx = np.arange(a, b)
        plain = idx[idx % p == 0] if p > 1 else idx
        t = np.asarray(tr.t, dtype=float)
        tp = t[plain]
        for i in range(tr.q.shape[1]):
            self._series(f"{base}/torque/joint{i + 1}", tp, tr.tau[plain, i],
                         f"{label} τ {self._jnames[i]}", col)
            self._series(f"{base}/joints/q{i + 1}", tp, tr.q[plain, i],
                         f"{label} q {self._jnames[i]}", col)
        # Δτ needs the row before a; tick 0 has none.
        d0 = max(a, 1)
        if b > d0:
            didx = np.arange(d0, b)
            dtau = tr.tau[d0:b] - tr.tau[d0 - 1:b - 1]
            peak = np.abs(dtau).max(axis=1, initial=0.0)
            pidx, pk = _block_peaks(didx, peak[:, None], p)
            self._series(f"{base}/continuity/max_abs_dtau", t[pidx], pk[:, 0],
                         f"{label} max |Δτ| [N m]", col, width=2.0, policy="max")
            if tr.dt > 0:
                self._series(f"{base}/continuity/torque_rate", t[pidx], pk[:, 0] / tr.dt,
                             f"{label} torque rate [N m/s]", col, width=2.0, policy="max")
            if np.isfinite(peak).any():
                self._peak = max(self._peak, float(np.nanmax(peak)))
            jidx, jd = _block_peaks(didx, dtau, p)
            for i in range(tr.q.shape[1]):
                self._series(f"{base}/torque_change/joint{i + 1}", t[jidx], jd[:, i],
                             f"{label} Δτ {self._jnames[i]}", col, policy="minmax")
        for j, task in enumerate(tr.task_names):
            te = entity_label(task)
            self._series(f"{base}/activation/{te}", tp, tr.beta[plain, j], f"{label} β {task}", col)
            self._series(f"{base}/task_error/{te}", tp, tr.task_error[plain, j],
                         f"{label} e {task}", col)
        self._series(f"{base}/in_transition", tp, transition_flag(tp, events),
                     f"{label} in transition", col, width=1.0)
        titles = diagnostic_views()
        for entity, (values, policy) in diagnostic_values(tr, plain).items():
            self._series(f"{base}/{entity}", tp, values, f"{label} {titles[entity]}", col,
                         policy=policy)
        ends = np.array([t[a], t[b - 1]])
        for path, value, name, c in self._limits:
            self._series(path, ends, np.array([value, value]), name, c, width=1.0)
        self._arm_rows(tr, a, b, last)

    def _arm_steps(self, tr: Trace) -> int:
        if self.arm_every is not None:
            return max(1, int(self.arm_every))
        return max(1, int(round(1.0 / (VIEW_HZ * tr.dt)))) if tr.dt > 0 else 1

    def _arm_rows(self, tr: Trace, a: int, b: int, last: bool) -> None:
        rr, rec, base = self.rr, self.rec, self.base
        step = self._arm_steps(tr)
        idx = np.arange(a + (-a) % step, b, step)
        if last and b - 1 != (idx[-1] if len(idx) else self._arm_done):
            idx = np.append(idx, b - 1)  # the run's final pose
        if len(idx) == 0:
            return
        self._arm_done = int(idx[-1])
        t3 = np.asarray(tr.t[idx], dtype=float)
        g = self._geom
        if g is not None and self._qidx is not None:
            pos, quat = g.poses(np.nan_to_num(tr.q[idx]), self._qidx)
            for bi, body in enumerate(g.arm_bodies):
                bp = f"{base}/arm/{entity_label(g.body_names[body])}"
                rr.send_columns(bp, indexes=[rr.TimeColumn(TIMELINE, duration=t3)],
                                columns=rr.Transform3D.columns(translation=pos[:, bi],
                                                               quaternion=quat[:, bi]),
                                recording=rec)
                if bp not in self._styled:
                    self._styled.add(bp)
                    self.entities.append(bp)
        for path, pos, quat in ((f"{base}/ee_target", tr.ee_target[idx],
                                 getattr(tr, "ee_target_quat", None)),
                                (f"{base}/ee_frame", tr.ee_pos[idx], tr.ee_quat)):
            ok = np.isfinite(pos).all(1)
            if not ok.any():
                continue
            q = np.tile([1.0, 0.0, 0.0, 0.0], (len(idx), 1)) if quat is None else quat[idx].copy()
            q[~np.isfinite(q).all(1)] = [1.0, 0.0, 0.0, 0.0]  # no recorded orientation
            rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t3[ok])],
                            columns=rr.Transform3D.columns(translation=pos[ok],
                                                           quaternion=q[ok][:, [1, 2, 3, 0]]),
                            recording=rec)
            if path not in self._styled:
                self._styled.add(path)
                self.entities.append(path)

    # ---------------------------------------------------------------- events, paths
    def events(self, events: Sequence[Any]) -> None:
        """Log the events not logged yet (``events`` is the run's list so far): the events
        table, and ▶/◀ markers in the continuity plots at transition starts and ends."""
        rr, rec, base, label = self.rr, self.rec, self.base, self.info.label
        new = list(events[self._events_done:])
        if not new:
            return
        self._events_done += len(new)
        ev_t = np.array([e.t for e in new], dtype=float)
        text = [event_text(e, label) for e in new]
        level = ["WARN" if e.kind in ("fallback", "saturation") else "INFO" for e in new]
        rr.send_columns(f"{base}/events", indexes=[rr.TimeColumn(TIMELINE, duration=ev_t)],
                        columns=rr.TextLog.columns(text=text, level=level), recording=rec)
        if f"{base}/events" not in self._styled:
            self._styled.add(f"{base}/events")
            self.entities.append(f"{base}/events")
        if self.marker_level is not None:
            h_dtau = self.marker_level
        else:  # live: the largest step so far
            h_dtau = self._peak if self._peak > 0 else 0.5 * PANDA_TORQUE_RATE_LIMIT * 1e-3
        h_rate = 0.82 * RATE_AXIS_MAX  # between the limit and the top of the rate plot's axis
        lift = 1.04 + 0.05 * self.info.index  # runs' markers one over the other, not on top
        for kind, marker, what in (("transition_start", "right", "transition start"),
                                   ("transition_end", "left", "transition end"),
                                   ("task_inserted", "up", "task inserted"),
                                   ("task_removed", "down", "task removed")):
            ts = np.array([e.t for e in new if e.kind == kind], dtype=float)
            self._points(f"{base}/continuity/{kind}", ts, np.full(len(ts), h_dtau * lift),
                         f"{label} {what}", marker)
            self._points(f"{base}/continuity/rate_{kind}", ts, np.full(len(ts), h_rate * lift),
                         f"{label} {what}", marker)

    def finish(self, tr: Trace) -> None:
        """The EE and target paths of the whole run (static line strips)."""
        rr, rec, base = self.rr, self.rec, self.base
        N = tr.n_ticks
        if N == 0:
            return
        step = max(1, int(round(1.0 / (VIEW_HZ * tr.dt)))) if tr.dt > 0 else 1
        idx = np.append(np.arange(0, N, step), N - 1)
        for path, arr, color, radius in ((f"{base}/ee_path", tr.ee_pos, self.color, 0.004),
                                         (f"{base}/ee_target_path", tr.ee_target,
                                          [40, 200, 40, 255], 0.003)):
            pts = arr[idx]
            pts = pts[np.isfinite(pts).all(1)]
            if len(pts) >= 2:
                rr.log(path, rr.LineStrips3D([pts], colors=[color], radii=radius), static=True,
                       recording=rec)


def _marker_level(runs: Sequence[tuple[str, Trace]]) -> float:
    """Height of the transition markers in the |Δτ| plot: just above the largest |Δτ| of all
    runs shown, so they sit over the data, never on it."""
    peak = 0.0
    for _, tr in runs:
        N = tr.n_ticks
        if N > 1:
            d = np.abs(np.diff(tr.tau[:N], axis=0))
            if np.isfinite(d).any():
                peak = max(peak, float(np.nanmax(d)))
    return peak if peak > 0 else 0.5 * PANDA_TORQUE_RATE_LIMIT * 1e-3


def build_recording(runs: list[tuple[str, Trace]], save: str | Path | None,
                    model_path: str | Path | None = None, *, spawn: bool = True) -> dict[str, Any]:
    """Log ``runs`` (label, trace) into one Rerun recording with :func:`blueprint`.

    ``save``: write an ``.rrd`` there (headless); otherwise spawn a viewer (``spawn=True``) and
    stream to it. ``model_path`` overrides each run's ``meta["model_path"]`` (default
    ``models/panda.xml``) for the 3D view and the joint limits; a model that does not load
    only drops those (a warning in the result). Returns a dict with ``entities`` (paths
    logged), ``warnings``, ``path`` (the .rrd or None), ``recording`` (the stream) and
    ``infos`` (the :class:`RunInfo` of each run).
    """
    import rerun as rr

    if not runs:
        raise ValueError("build_recording: no runs given")
    labels = [entity_label(lbl) for lbl, _ in runs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"build_recording: run labels are not unique as entity paths: {labels}")
    rec = rr.RecordingStream("hqp-bench", recording_id=uuid.uuid4())
    infos = [run_info(lbl, k, tr) for k, (lbl, tr) in enumerate(runs)]
    for group in scenes(infos).values():  # the first run of each scene solid, the rest ghosts
        for k, info in enumerate(group):
            info.ghost = k > 0
    bp = blueprint(infos)
    if save is not None:
        save = Path(save)
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save), default_blueprint=bp)
    elif spawn:
        from hqp_bench.viz.viewer import cannot_spawn, viewer_executable

        why = cannot_spawn()
        if why:
            raise RuntimeError(f"cannot open the Rerun viewer: {why}")
        # the venv's viewer, also when the venv is not activated (rec.spawn looks on PATH only)
        rr.spawn(connect=True, default_blueprint=bp, recording=rec,
                 executable_path=viewer_executable())
    level = _marker_level(runs)
    entities: list[str] = []
    warnings: list[str] = []
    if len(infos) > COLOR_KEY_MAX:
        rr.log(KEY_ENTITY, rr.TextDocument(color_key(infos), media_type=rr.MediaType.MARKDOWN),
               static=True, recording=rec)
    for info, (label, tr) in zip(infos, runs):
        if tr.n_ticks == 0:
            warnings.append(f"run {label!r} has no ticks")
            continue
        lg = RunLogger(rec, info, model_path=model_path, marker_level=level)
        lg.start(tr)
        lg.rows(tr, 0, tr.n_ticks, events=tr.events, last=True)
        lg.events(tr.events)
        lg.finish(tr)
        entities += lg.entities
        warnings += lg.warnings
    rec.flush()
    if save is not None:
        rec.disconnect()  # closes the file sink: the .rrd footer is written now
    return {"entities": entities, "warnings": warnings, "path": save, "recording": rec,
            "infos": infos}


def _unique_labels(paths: Sequence[Path]) -> list[str]:
    out: list[str] = []
    seen: dict[str, int] = {}
    for p in paths:
        lbl = entity_label(p.stem)
        if lbl in seen:
            seen[lbl] += 1
            lbl = f"{lbl}-{seen[lbl]}"
        else:
            seen[lbl] = 1
        out.append(lbl)
    return out


def view_main(paths: list[str], save: str | None, model_path: str | None = None) -> int:
    """``hqp-bench view RUN.mcap [RUN.mcap ...] [--save out.rrd]``: runs labelled by file stem
    (a repeated stem gets ``-2``, ``-3``...). Returns 0 on success, 2 on bad input (a missing
    or unreadable file, no files, a --save path not ending in .rrd; one line on stderr), 1 if
    no viewer can open here (no ``rerun`` executable, no display: one line, checked before the
    files are read) or Rerun itself fails."""
    from hqp_bench.io.record import load

    if not paths:
        print("hqp-bench view: no MCAP files given", file=sys.stderr)
        return 2
    if save is not None and Path(save).suffix != ".rrd":
        print(f"hqp-bench view: --save {save}: the output must end in .rrd", file=sys.stderr)
        return 2
    if save is None:
        from hqp_bench.viz.viewer import cannot_spawn

        why = cannot_spawn()
        if why:  # said at once, before the files are read and a viewer is waited for
            print(f"hqp-bench view: cannot open the Rerun viewer: {why}; write a file instead "
                  f"with --save out.rrd", file=sys.stderr)
            return 1
    files = [Path(p) for p in paths]
    runs = []
    for label, p in zip(_unique_labels(files), files):
        try:
            runs.append((label, load(p)))
        except (FileNotFoundError, ValueError) as exc:
            print(f"hqp-bench view: {exc}", file=sys.stderr)
            return 2
    try:
        result = build_recording(runs, save, model_path=model_path)
    except (FileNotFoundError, ValueError) as exc:
        print(f"hqp-bench view: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - e.g. the viewer could not be spawned
        hint = "" if save is not None else " (use --save out.rrd to write a file instead)"
        print(f"hqp-bench view: {type(exc).__name__}: {exc}{hint}", file=sys.stderr)
        return 1
    for w in result["warnings"]:
        print(f"hqp-bench view: warning: {w}", file=sys.stderr)
    if save is not None:
        from hqp_bench.viz.viewer import open_command

        print(f"wrote {save} ({len(runs)} run{'s' if len(runs) != 1 else ''}); open with: "
              f"{open_command(save)}")
    return 0
