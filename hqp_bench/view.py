"""Viewing runs in Rerun: one recording with every run overlaid, a blueprint, a 3D arm.

:func:`build_recording` turns ``(label, Trace)`` pairs into a Rerun recording, logging each
per-tick series in bulk with ``rr.send_columns`` on the ``sim_time`` timeline (a duration, s);
:func:`view_main` is the ``hqp-bench view`` command (MCAP files in, viewer or ``.rrd`` out).

Entity paths, per run ``runs/<label>/``::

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
    arm/<body>/geoms           its collision geoms (Capsules3D / Ellipsoids3D / Boxes3D / ...)
    obstacles/<name>           model geoms that are not part of the arm, and the obstacles of
                               meta["obstacles"] or of the scenario YAML in meta["scenario"]
    ee_path, ee_target_path    LineStrips3D of the EE and target paths; ee_target: moving point

The blueprint has one TimeSeriesView per group with every run in it (so "with transition" and
"without" overlay in the same plots), a Spatial3DView of the arms and a TextLogView of events.
"""

from __future__ import annotations

import re
import sys
import uuid
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hqp_bench.trace import Trace

__all__ = ["build_recording", "view_main", "entity_label", "VIEW_HZ"]

VIEW_HZ = 60.0  # rate of the 3D poses
TIMELINE = "sim_time"

_JOINT_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                 (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
_RUN_COLORS = [(70, 130, 220), (230, 120, 40), (60, 170, 90), (200, 60, 160), (120, 120, 120)]


def entity_label(label: str) -> str:
    """A run label usable as one entity-path part (letters, digits, ``_-.``)."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(label)).strip("_")
    return out or "run"


def _shade(rgb: tuple[int, int, int], k: int, n: int) -> list[int]:
    """Colour of series ``rgb`` for run k of n: run 0 as is, later runs lighter/darker."""
    if n <= 1 or k == 0:
        return [*rgb, 255]
    f = [0.55, 1.45, 0.35, 1.7][(k - 1) % 4]
    if f < 1:
        c = [int(v * f) for v in rgb]
    else:
        c = [int(v + (255 - v) * (f - 1)) for v in rgb]
    return [*c, 255]


# --------------------------------------------------------------------------- model geometry
def _resolve_model(trace: Trace, model_path: str | Path | None) -> Path:
    from hqp_bench.robot import DEFAULT_MODEL

    if model_path is not None:
        return Path(model_path)
    mp = trace.meta.get("model_path") if isinstance(trace.meta, dict) else None
    if not mp:
        model = _scenario(trace.meta).get("model")
        if isinstance(model, str) and (DEFAULT_MODEL.parent / f"{model}.xml").is_file():
            return DEFAULT_MODEL.parent / f"{model}.xml"
        return DEFAULT_MODEL
    p = Path(str(mp))
    if p.is_absolute() or p.exists():
        return p
    from hqp_bench.resources import checkout_root

    root = checkout_root()
    return root / p if root is not None and (root / p).exists() else p


class _ArmGeometry:
    """Bodies and geoms of a MuJoCo model split into the arm and the obstacles."""

    def __init__(self, path: Path) -> None:
        import mujoco

        from hqp_bench.robot import load_model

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

    def geom_archetypes(self, geoms: Sequence[int], world: bool,
                        color: list[int]) -> list[tuple[str, Any]]:
        import rerun as rr

        cls = {"capsules": rr.Capsules3D, "cylinders": rr.Cylinders3D,
               "ellipsoids": rr.Ellipsoids3D, "boxes": rr.Boxes3D}
        fill = rr.components.FillMode.Solid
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
    if not isinstance(items, list):
        items = _scenario(meta).get("obstacles")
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


# --------------------------------------------------------------------------- logging
def _transition_flag(trace: Trace) -> np.ndarray:
    t = trace.t[: trace.n_ticks]
    flag = np.zeros(len(t))
    start = None
    for ev in trace.events:
        if ev.kind == "transition_start":
            start = ev.t if start is None else start
        elif ev.kind == "transition_end" and start is not None:
            flag[(t >= start - 1e-12) & (t < ev.t - 1e-12)] = 1.0
            start = None
    if start is not None:
        flag[t >= start - 1e-12] = 1.0
    return flag


class _Logger:
    def __init__(self, rec) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.entities: list[str] = []

    def series(self, path: str, t: np.ndarray, values: np.ndarray, name: str,
               color: list[int], width: float = 1.5, drop_nan: bool = True) -> None:
        rr = self.rr
        values = np.asarray(values, dtype=float)
        if drop_nan:
            ok = np.isfinite(values)
            if not ok.any():
                return
            if not ok.all():
                t, values = t[ok], values[ok]
        rr.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True,
               recording=self.rec)
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=values), recording=self.rec)
        self.entities.append(path)

    def constant(self, path: str, t0: float, t1: float, value: float, name: str,
                 color: list[int]) -> None:
        self.series(path, np.array([t0, t1]), np.array([value, value]), name, color, width=1.0)


def _log_run(lg: _Logger, k: int, n_runs: int, label: str, tr: Trace,
             model_path: str | Path | None) -> dict[str, Any]:
    rr = lg.rr
    rec = lg.rec
    L = entity_label(label)
    base = f"runs/{L}"
    N = tr.n_ticks
    t = np.asarray(tr.t[:N], dtype=float)
    info: dict[str, Any] = {"base": base, "tasks": [], "joints": [], "warnings": []}
    if N == 0:
        info["warnings"].append(f"run {label!r} has no ticks")
        return info
    nj = tr.q.shape[1]
    jl = [f"joint{i + 1}" for i in range(nj)]
    jname = list(tr.joint_names) if len(tr.joint_names) == nj else jl
    col = lambda i: _shade(_JOINT_COLORS[i % len(_JOINT_COLORS)], k, n_runs)  # noqa: E731
    run_color = [*_RUN_COLORS[k % len(_RUN_COLORS)], 255]

    tau = tr.tau[:N]
    dtau = np.diff(tau, axis=0)
    for i in range(nj):
        lg.series(f"{base}/torque/{jl[i]}", t, tau[:, i], f"{label} τ {jname[i]}", col(i))
        if N > 1:
            lg.series(f"{base}/torque_change/{jl[i]}", t[1:], dtau[:, i],
                      f"{label} Δτ {jname[i]}", col(i))
    for j, task in enumerate(tr.task_names):
        te = entity_label(task)
        c = _shade(_JOINT_COLORS[(j + 3) % len(_JOINT_COLORS)], k, n_runs)
        lg.series(f"{base}/activation/{te}", t, tr.beta[:N, j], f"{label} β {task}", c)
        lg.series(f"{base}/task_error/{te}", t, tr.task_error[:N, j], f"{label} e {task}", c)
        info["tasks"].append(te)
    lg.series(f"{base}/in_transition", t, _transition_flag(tr), f"{label} in transition",
              run_color, width=1.0)

    # joints with limits
    geom = None
    mpath = _resolve_model(tr, model_path)
    try:
        geom = _ArmGeometry(mpath)
    except (FileNotFoundError, ValueError) as exc:
        info["warnings"].append(f"run {label!r}: no 3D view and no model limits ({exc})")
    hard = None
    if geom is not None:
        qidx = geom.qpos_index(tr.joint_names)
        if qidx is not None:
            m = geom.model
            jid = {}
            for jj in range(m.njnt):
                jid[int(m.jnt_qposadr[jj])] = jj
            lo = np.array([m.jnt_range[jid[a], 0] if a in jid and m.jnt_limited[jid[a]] else np.nan
                           for a in qidx])
            hi = np.array([m.jnt_range[jid[a], 1] if a in jid and m.jnt_limited[jid[a]] else np.nan
                           for a in qidx])
            hard = (lo, hi)
    soft = _soft_limits(tr.meta, tr.joint_names if len(tr.joint_names) == nj else jl)
    grey, amber = [90, 90, 90, 255], [230, 160, 20, 255]
    for i in range(nj):
        qp = f"{base}/joints/q{i + 1}"
        lg.series(qp, t, tr.q[:N, i], f"{label} q {jname[i]}", col(i))
        if hard is not None and np.isfinite(hard[0][i]):
            lg.constant(f"{qp}/hard_min", t[0], t[-1], hard[0][i], "hard limit", grey)
            lg.constant(f"{qp}/hard_max", t[0], t[-1], hard[1][i], "hard limit", grey)
        if soft is not None and np.isfinite(soft[0][i]):
            lg.constant(f"{qp}/soft_min", t[0], t[-1], soft[0][i], "soft limit", amber)
            lg.constant(f"{qp}/soft_max", t[0], t[-1], soft[1][i], "soft limit", amber)
        info["joints"].append(f"q{i + 1}")

    lg.series(f"{base}/manipulability", t, tr.manipulability[:N], f"{label} manipulability",
              run_color)
    lg.series(f"{base}/obstacle_distance", t, tr.min_obstacle_distance[:N],
              f"{label} min obstacle distance [m]", run_color)
    lg.series(f"{base}/controller_time", t, tr.solve_time[:N] * 1e3,
              f"{label} controller time [ms]", run_color)
    ee_err = np.linalg.norm(tr.ee_pos[:N] - tr.ee_target[:N], axis=1)
    lg.series(f"{base}/ee_error", t, ee_err, f"{label} EE position error [m]", run_color)

    # events
    if tr.events:
        ev_t = np.array([e.t for e in tr.events], dtype=float)
        text = [f"{e.kind}: {e.detail}" if e.detail else e.kind for e in tr.events]
        level = ["WARN" if e.kind in ("fallback", "saturation") else "INFO" for e in tr.events]
        rr.send_columns(f"{base}/events", indexes=[rr.TimeColumn(TIMELINE, duration=ev_t)],
                        columns=rr.TextLog.columns(text=text, level=level), recording=rec)
        lg.entities.append(f"{base}/events")

    # 3D
    step = max(1, int(round(1.0 / (VIEW_HZ * tr.dt)))) if tr.dt > 0 else 1
    idx = np.arange(0, N, step)
    if idx[-1] != N - 1:
        idx = np.append(idx, N - 1)
    t3 = t[idx]
    if geom is not None:
        qidx = geom.qpos_index(tr.joint_names)
        if qidx is None:
            info["warnings"].append(f"run {label!r}: joints {tr.joint_names} do not match the "
                                    f"model {mpath}; no 3D arm")
        else:
            q = np.nan_to_num(tr.q[idx])
            pos, quat = geom.poses(q, qidx)
            arm_color = [*_RUN_COLORS[k % len(_RUN_COLORS)], 200]
            for bi, b in enumerate(geom.arm_bodies):
                bp = f"{base}/arm/{entity_label(geom.body_names[b])}"
                rr.send_columns(bp, indexes=[rr.TimeColumn(TIMELINE, duration=t3)],
                                columns=rr.Transform3D.columns(translation=pos[:, bi],
                                                               quaternion=quat[:, bi]),
                                recording=rec)
                lg.entities.append(bp)
                gs = [g for g in geom.arm_geoms if int(geom.model.geom_bodyid[g]) == b]
                for kind, arch in geom.geom_archetypes(gs, world=False, color=arm_color):
                    rr.log(f"{bp}/geoms/{kind}", arch, static=True, recording=rec)
            obst_color = [200, 60, 60, 160]
            for g in geom.obstacle_geoms:
                name = geom._mj.mj_id2name(geom.model, geom._mj.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
                for _, arch in geom.geom_archetypes([g], world=True, color=obst_color):
                    rr.log(f"{base}/obstacles/{entity_label(name)}", arch, static=True,
                           recording=rec)
                    lg.entities.append(f"{base}/obstacles/{entity_label(name)}")
    drawn = {k.rsplit("/", 1)[-1] for k in lg.entities if k.startswith(f"{base}/obstacles/")}
    for name, arch in _meta_obstacles(tr.meta, [200, 60, 60, 160], skip=drawn):
        rr.log(f"{base}/obstacles/{name}", arch, static=True, recording=rec)
        lg.entities.append(f"{base}/obstacles/{name}")

    ee = tr.ee_pos[idx]
    ok = np.isfinite(ee).all(1)
    if ok.sum() >= 2:
        rr.log(f"{base}/ee_path", rr.LineStrips3D([ee[ok]], colors=[run_color], radii=0.002),
               static=True, recording=rec)
    tg = tr.ee_target[idx]
    okt = np.isfinite(tg).all(1)
    if okt.sum() >= 2:
        rr.log(f"{base}/ee_target_path",
               rr.LineStrips3D([tg[okt]], colors=[[40, 200, 40, 255]], radii=0.0015),
               static=True, recording=rec)
    if okt.any():
        rr.log(f"{base}/ee_target", rr.Points3D.from_fields(colors=[[40, 200, 40, 255]],
                                                            radii=[0.012]),
               static=True, recording=rec)
        rr.send_columns(f"{base}/ee_target", indexes=[rr.TimeColumn(TIMELINE, duration=t3[okt])],
                        columns=rr.Points3D.columns(positions=tg[okt]), recording=rec)
        lg.entities.append(f"{base}/ee_target")
    return info


def _blueprint(infos: list[dict[str, Any]]):
    import rerun.blueprint as rrb

    bases = [inf["base"] for inf in infos]

    def ts(name: str, rel: str) -> Any:
        return rrb.TimeSeriesView(name=name, origin="/",
                                  contents=[f"+ {b}/{rel}" for b in bases])

    joints = sorted({j for inf in infos for j in inf["joints"]},
                    key=lambda s: int(s[1:]) if s[1:].isdigit() else 0)
    control = rrb.Vertical(
        ts("Torque τ [N m]", "torque/**"),
        ts("Torque change Δτ per tick [N m]", "torque_change/**"),
        ts("Activation β", "activation/**"),
        ts("Task error", "task_error/**"),
        ts("In transition", "in_transition"),
        row_shares=[3, 3, 2, 2, 1],
        name="Control",
    )
    joint_views = [rrb.TimeSeriesView(name=f"{j} [rad]", origin="/",
                                      contents=[f"+ {b}/joints/{j}/**" for b in bases])
                   for j in joints]
    jgrid = rrb.Grid(*joint_views, grid_columns=2, name="Joints") if joint_views else None
    diag = rrb.Vertical(
        ts("Manipulability", "manipulability"),
        ts("Min. obstacle distance [m]", "obstacle_distance"),
        ts("EE position error [m]", "ee_error"),
        ts("Controller time [ms]", "controller_time"),
        name="Diagnostics",
    )
    tabs = [control] + ([jgrid] if jgrid is not None else []) + [diag]
    space = rrb.Spatial3DView(name="Arm", origin="/",
                              contents=[f"+ {b}/{rel}" for b in bases
                                        for rel in ("arm/**", "obstacles/**", "ee_path",
                                                    "ee_target_path", "ee_target")])
    events = rrb.TextLogView(name="Events", origin="/",
                             contents=[f"+ {b}/events" for b in bases])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(space, events, row_shares=[3, 1]),
            rrb.Tabs(*tabs),
            column_shares=[2, 3],
        ),
        collapse_panels=False,
    )


def build_recording(runs: list[tuple[str, Trace]], save: str | Path | None,
                    model_path: str | Path | None = None, *, spawn: bool = True) -> dict[str, Any]:
    """Log ``runs`` (label, trace) into one Rerun recording with a blueprint.

    ``save``: write an ``.rrd`` there (headless); otherwise spawn a viewer (``spawn=True``) and
    stream to it. ``model_path`` overrides each run's ``meta["model_path"]`` (default
    ``models/panda.xml``) for the 3D view and the joint limits; a model that does not load
    only drops those (a warning in the result). Returns a dict with ``entities`` (paths
    logged), ``warnings``, ``path`` (the .rrd or None) and ``recording`` (the stream).
    """
    import rerun as rr

    if not runs:
        raise ValueError("build_recording: no runs given")
    labels = [entity_label(lbl) for lbl, _ in runs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"build_recording: run labels are not unique as entity paths: {labels}")
    rec = rr.RecordingStream("hqp-bench", recording_id=uuid.uuid4())
    infos_stub = [{"base": f"runs/{lbl}", "joints": [f"q{i + 1}" for i in range(tr.q.shape[1])],
                   "tasks": []} for lbl, (_, tr) in zip(labels, runs)]
    bp = _blueprint(infos_stub)
    if save is not None:
        save = Path(save)
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save), default_blueprint=bp)
    elif spawn:
        rec.spawn(default_blueprint=bp)
    lg = _Logger(rec)
    warnings: list[str] = []
    for k, (label, tr) in enumerate(runs):
        info = _log_run(lg, k, len(runs), label, tr, model_path)
        warnings.extend(info["warnings"])
    rec.flush()
    if save is not None:
        rec.disconnect()  # closes the file sink: the .rrd footer is written now
    return {"entities": lg.entities, "warnings": warnings, "path": save, "recording": rec}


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
    Rerun itself fails (e.g. no viewer can be spawned)."""
    from hqp_bench.record import load

    if not paths:
        print("hqp-bench view: no MCAP files given", file=sys.stderr)
        return 2
    if save is not None and Path(save).suffix != ".rrd":
        print(f"hqp-bench view: --save {save}: the output must end in .rrd", file=sys.stderr)
        return 2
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
        print(f"wrote {save} ({len(runs)} run(s)); open with: rerun {save}")
    return 0
