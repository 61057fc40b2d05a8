"""The scenario's MuJoCo model: the MJCF file it names (``panda`` or a path), compiled with its
obstacles as world geoms, and the name and geometry look-ups the checks need.
"""

from __future__ import annotations

import typing
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hqp_bench.robots import ROBOTS

#: ``model:`` names: the registered robots' model files (hqp_bench.robots)
BUILTIN_MODELS = {name: robot.model_path for name, robot in ROBOTS.items()}


def _resolve_model(model: str, base_dir: Path) -> Path:
    if model in BUILTIN_MODELS:
        return BUILTIN_MODELS[model]
    p = Path(model)
    return p if p.is_absolute() else base_dir / p


def _compile(model_path: Path, obstacles: typing.Sequence[Any]) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(model_path))
    for ob in obstacles:
        g = spec.worldbody.add_geom()
        g.name = ob.name
        g.contype = 1
        g.conaffinity = 1
        g.rgba = list(ob.rgba)
        if ob.type == "sphere":
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [ob.radius, 0.0, 0.0]
            g.pos = list(ob.pos)
        elif ob.type in ("capsule", "cylinder"):
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE if ob.type == "capsule" else mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [ob.radius, 0.0, 0.0]
            g.fromto = list(ob.from_) + list(ob.to)
        else:
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = list(ob.size)
            g.pos = list(ob.pos)
            quat = np.zeros(4)
            mujoco.mju_euler2Quat(quat, np.radians(ob.euler_deg), "xyz")
            g.quat = quat
    return spec.compile()


def _moving_geoms(m: mujoco.MjModel) -> list[int]:
    def moves(body: int) -> bool:
        while body > 0:
            if m.body_jntnum[body] > 0:
                return True
            body = int(m.body_parentid[body])
        return False
    return [g for g in range(m.ngeom) if moves(int(m.geom_bodyid[g]))]


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(n)]


__all__ = ["BUILTIN_MODELS"]
