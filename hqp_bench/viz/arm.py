"""The arm and the obstacles of a MuJoCo model as Rerun geometry: which model a run's
recording was made with (:func:`resolve_model`) and its bodies, poses and geoms
(:class:`ArmGeometry`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hqp_bench.viz.meta import scenario_of

__all__ = ["resolve_model", "ArmGeometry"]


def resolve_model(meta: dict, model_path: str | Path | None) -> Path:
    from hqp_bench.model.robot import DEFAULT_MODEL

    if model_path is not None:
        return Path(model_path)
    mp = meta.get("model_path") if isinstance(meta, dict) else None
    if not mp:
        model = scenario_of(meta).get("model")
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


class ArmGeometry:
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
