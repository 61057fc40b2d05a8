"""The controller's own model of the arm (rigid-body dynamics and kinematics from MuJoCo).

It owns a private ``MjData`` fed with the *measured* joint state each tick; it never sees the
plant's simulation state. Everything the tasks and the controller need comes from here:
``M`` (mj_fullM), ``h`` (the non-inertial joint torques, eq. 6: ``C q̇ + g`` plus the model's
passive joint damping, so that ``τ = M q̈ + h`` is exactly MuJoCo's inverse dynamics), frame
poses, Jacobians and ``J̇ q̇`` (mj_jacDot).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hqp_bench.arrays import all_finite
from hqp_bench.kernels.build import compiled_overload, mujoco_at, rows_kernel
from hqp_bench.kernels.mujoco_c import handles as c_handles
from hqp_bench.resources import models_dir

MODELS_DIR = models_dir()
DEFAULT_MODEL = MODELS_DIR / "panda.xml"


def load_model(path: str | Path = DEFAULT_MODEL) -> mujoco.MjModel:
    """Load an MJCF file, with a message that names the file when it cannot be loaded."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # mujoco reports XML and compile errors as ValueError
        raise ValueError(f"model file {path} does not load: {exc}") from None


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity and torque limits of the actuated joints."""

    q_min: np.ndarray
    q_max: np.ndarray
    tau_max: np.ndarray


class RobotModel:
    """Dynamics and kinematics of a fixed-base, fully actuated arm at the measured state."""

    def __init__(self, model: mujoco.MjModel) -> None:
        if model.nv != model.nq:
            raise ValueError("RobotModel expects hinge/slide joints only (nq == nv)")
        if model.nu != model.nv:
            raise ValueError(f"RobotModel expects one actuator per joint, got nu={model.nu}, nv={model.nv}")
        # A private copy: contacts are of no use to the controller (distances come from
        # mj_geomDistance), so the collision pipeline is switched off in its model only.
        model = copy.copy(model)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.model = model
        self.data = mujoco.MjData(model)
        # views of the data's state and force arrays, made once (each attribute access of
        # MjData builds a new view)
        d = self.data
        self._qpos, self._qvel = d.qpos, d.qvel
        self._bias, self._passive = d.qfrc_bias, d.qfrc_passive
        self.n = model.nv
        self.joint_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                            for j in range(model.njnt)]
        self.limits = JointLimits(
            q_min=model.jnt_range[:, 0].copy(),
            q_max=model.jnt_range[:, 1].copy(),
            tau_max=np.abs(model.actuator_ctrlrange[:, 1]).copy(),
        )
        self._M = np.zeros((self.n, self.n))
        self._h = np.zeros(self.n)
        self._jacdot = np.zeros((6, self.n))
        self._site_cache: dict[str, int] = {}
        self.q = np.zeros(self.n)
        self.qd = np.zeros(self.n)
        # the compiled row assembly when the compiled core is in use (use_compiled), and the
        # model's and data's C handles for its MuJoCo calls (hqp_bench.kernels.mujoco_c)
        self.kernel = None
        self._handles: tuple | None = None
        self._update_call: tuple | None = None  # update's compiled call (_bind_update)

    def use_compiled(self, kernel) -> None:
        """Update through the compiled core's :func:`~hqp_bench.kernels.rows.robot_update`
        (the same MuJoCo functions, called from the kernel: the same numbers); None: through
        the bindings.

        A MuJoCo error inside a kernel call cannot become a Python exception: MuJoCo's own
        handler ends the process. Of the functions the update calls, only the arena (the
        constraints and the stack of ``<size memory>``) can fail, so a model whose update
        could run out of it stays on the bindings (where the error is a ``FatalError``): the
        update's worst case, every limited joint past its lower limit, must use at most half
        the arena (:meth:`arena_ample`)."""
        self.kernel = kernel if kernel is not None and self.arena_ample() else None

    def arena_ample(self) -> bool:
        """Whether the worst case of :meth:`update` (every limited joint past its lower
        limit, so every limit row present) uses at most half of the data's arena, measured
        on a data of its own through the bindings; False if it fails."""
        m = self.model
        probe = mujoco.MjData(m)
        lower = m.jnt_range[:, 0] - 1.0
        probe.qpos[:] = np.where(m.jnt_limited.astype(bool), lower, 0.0)
        probe.qvel[:] = 1.0
        try:
            mujoco.mj_fwdPosition(m, probe)
            mujoco.mj_fwdVelocity(m, probe)
        except mujoco.FatalError:
            return False
        return 2 * int(probe.maxuse_arena) <= int(m.narena)

    @property
    def handles(self) -> np.ndarray:
        """``[mjModel*, mjData*, nv]`` of :attr:`model` and :attr:`data` for the compiled core's
        MuJoCo calls (made again if ``data`` was replaced)."""
        held = self._handles
        if held is None or held[0] is not self.data:
            held = self._handles = (self.data, c_handles(self.model, self.data))
        return held[1]

    def __getstate__(self) -> dict:
        """A copy or pickle: without the views of the data and the handles (the original's
        memory), which :meth:`__setstate__` makes anew for the copy's data."""
        state = dict(self.__dict__)
        for key in ("_qpos", "_qvel", "_bias", "_passive", "_handles", "_update_call"):
            state[key] = None
        state["kernel"] = self.kernel is not None  # (a module: loaded again by the copy)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.kernel = rows_kernel() if state["kernel"] else None
        d = self.data
        self.model = d.model  # (the same numbers: an unpickled data carries its own model)
        self._qpos, self._qvel = d.qpos, d.qvel
        self._bias, self._passive = d.qfrc_bias, d.qfrc_passive

    @classmethod
    def from_xml(cls, path: str | Path = DEFAULT_MODEL) -> "RobotModel":
        return cls(load_model(path))

    # -------------------------------------------------------------- state update
    def update(self, q: np.ndarray, qd: np.ndarray) -> bool:
        """Set the measured state and recompute kinematics, ``M`` and ``h``. Returns False,
        having changed nothing, when an entry of ``q`` or ``qd`` is not finite."""
        qpos, qvel = self._qpos, self._qvel
        kernel = self.kernel
        if kernel is not None:  # the same calls (and the check), from the kernel
            # (as it was built for: writable, C-contiguous float64 vectors)
            if type(q) is not np.ndarray or q.dtype != np.float64 or not q.flags.carray:
                q = np.array(q, dtype=float)
            if type(qd) is not np.ndarray or qd.dtype != np.float64 or not qd.flags.carray:
                qd = np.array(qd, dtype=float)
            bound = self._update_call
            if bound is None or bound[0] is not kernel or bound[1] is not self.data:
                bound = self._bind_update(kernel)
            # the overload checks no type: q and q̇ are checked above (writable, aligned,
            # C-contiguous float64) and here of one dimension; the others are the data's and
            # the model's own arrays, bound with it (any other q: the dispatcher)
            update = bound[2] if q.ndim == 1 and qd.ndim == 1 else kernel.robot_update
            if not update(mujoco_at, bound[3], q, qd, qpos, qvel, self._M, self._h, self._bias,
                          self._passive):
                return False
        else:
            if not all_finite(q, qd):
                return False
            d, m = self.data, self.model
            qpos[:] = q
            qvel[:] = qd
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)  # qfrc_bias by the RNE without accelerations
            mujoco.mj_fullM(m, d, self._M)
            np.subtract(self._bias, self._passive, out=self._h)
        self.q = qpos.copy()
        self.qd = qvel.copy()
        return True

    def _bind_update(self, kernel) -> tuple:
        """``(kernel, data, overload, handles)`` of :meth:`update`'s compiled call:
        ``robot_update``'s overload for the types of its arguments (the dispatcher works them
        out on every call: 1.1 of its 4.8 µs, measured), q and q̇ of the data's own type
        (C-contiguous, writable float64 vectors, as update checks them); made again when the
        kernel or the data is replaced."""
        handles = self.handles
        qpos, qvel = self._qpos, self._qvel
        entry = compiled_overload(kernel.robot_update,
                                  (mujoco_at, handles, qpos, qvel, qpos, qvel, self._M, self._h,
                                   self._bias, self._passive))
        self._update_call = (kernel, self.data, entry, handles)
        return self._update_call

    @property
    def M(self) -> np.ndarray:
        """Joint-space inertia matrix (armature included)."""
        return self._M

    @property
    def h(self) -> np.ndarray:
        """``C q̇ + g`` minus passive joint torques: ``τ = M q̈ + h`` (eq. 6)."""
        return self._h

    def inverse_dynamics(self, qdd: np.ndarray) -> np.ndarray:
        """``τ = M q̈ + h`` (eq. 6 with τ eliminated)."""
        return self._M @ qdd + self._h

    # -------------------------------------------------------------- kinematics
    def site_id(self, name: str) -> int:
        sid = self._site_cache.get(name)
        if sid is None:
            sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
            if sid < 0:
                raise KeyError(f"site {name!r} is not in the model")
            self._site_cache[name] = sid
        return sid

    def site_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation matrix (3, 3) of a site."""
        sid = self.site_id(name)
        return self.data.site_xpos[sid].copy(), self.data.site_xmat[sid].reshape(3, 3).copy()

    def site_jacobian(self, name: str) -> np.ndarray:
        """(6, n) world-frame Jacobian of a site: linear rows then angular rows."""
        sid = self.site_id(name)
        jac = np.zeros((6, self.n))
        mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], sid)
        return jac

    def site_jdot_qdot(self, name: str) -> np.ndarray:
        """``J̇ q̇`` (6,) of a site, world frame, linear then angular (mj_jacDot)."""
        sid = self.site_id(name)
        return self.point_jdot_qdot(self.data.site_xpos[sid], int(self.model.site_bodyid[sid]))

    def point_jdot_qdot(self, point: np.ndarray, body: int) -> np.ndarray:
        """``J̇ q̇`` (6,) of a world point attached to ``body`` (linear then angular)."""
        jd = self._jacdot
        mujoco.mj_jacDot(self.model, self.data, jd[:3], jd[3:], np.asarray(point, float), body)
        return jd @ self.data.qvel
