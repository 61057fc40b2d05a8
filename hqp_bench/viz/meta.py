"""What a run's ``meta`` (or the scenario YAML in it) says beyond its signals, for the view:
the scenario, the obstacles to draw, the soft joint limits. Unreadable parts are left out,
never an error."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from hqp_bench.viz.blueprint import PANDA_TORQUE_RATE_LIMIT, entity_label

__all__ = ["scenario_of", "meta_obstacles", "soft_limits", "torque_rate_limit"]


def scenario_of(meta: dict) -> dict:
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


def meta_obstacles(meta: dict, color: list[int],
                    skip: set[str] = frozenset()) -> list[tuple[str, Any]]:
    """Obstacles listed in ``meta["obstacles"]``, else in the scenario's ``obstacles``, in the
    scenario's format: ``{name, type: sphere, pos, radius}``, ``{name, type: capsule|cylinder,
    from, to, radius}``, ``{name, type: box, pos, size (half extents), euler_deg}``, optional
    ``rgba`` (0..1). Names in ``skip`` (already drawn from the model) are left out."""
    import mujoco
    import rerun as rr

    items = meta.get("obstacles") if isinstance(meta, dict) else None
    if not isinstance(items, list) or not any(isinstance(ob, dict) for ob in items):
        items = scenario_of(meta).get("obstacles")  # (a run's meta lists only their names)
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


def soft_limits(meta: dict, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray] | None:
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
        jl = scenario_of(meta).get("avoidance", {}).get("joint_limits") or {}
        if jl.get("enabled", True) and isinstance(jl.get("soft_limits_deg"), dict):
            return by_name(jl["soft_limits_deg"], np.pi / 180.0)
    except (AttributeError, TypeError, ValueError):
        pass
    return None


def torque_rate_limit(meta: dict) -> float | None:
    """The line of the torque-rate plot: the run's smallest per-joint limit (meta["drives"]);
    None for drives without one (the iiwa14's profile); the Panda's for a recording made
    before the drives were recorded."""
    drives = meta.get("drives") if isinstance(meta, dict) else None
    if not isinstance(drives, dict):
        return PANDA_TORQUE_RATE_LIMIT
    try:
        return float(min(drives["torque_rate"]))
    except (KeyError, TypeError, ValueError):
        return None
