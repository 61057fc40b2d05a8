"""The plant: a hardware-like interface (read q, q̇; write τ; advance one tick).

The controller talks to a :class:`Plant` exactly as it would to an EtherCAT drive chain, so it
could drive a real robot unchanged. :class:`MujocoPlant` is the simulated Panda at 2 kHz: it
saturates torque at the actuator limits, as a drive would, and reports when it did.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from hqp_bench.robot import DEFAULT_MODEL, load_model


@dataclass(frozen=True)
class JointState:
    """One measurement: time since start (s), joint positions (rad), velocities (rad/s)."""

    t: float
    q: np.ndarray
    qd: np.ndarray


class Plant(Protocol):
    """What the control loop needs from a robot, simulated or real."""

    n: int
    dt: float

    def read(self) -> JointState: ...

    def write(self, tau: np.ndarray) -> None: ...

    def step(self) -> None: ...


class MujocoPlant:
    """The simulated arm: one ``mj_step`` per 0.5 ms tick, torque saturated at the drive limits."""

    def __init__(self, model: mujoco.MjModel | str | Path = DEFAULT_MODEL,
                 q0: np.ndarray | None = None, qd0: np.ndarray | None = None) -> None:
        self.model = load_model(model) if isinstance(model, (str, Path)) else model
        self.data = mujoco.MjData(self.model)
        self.n = self.model.nu
        self.dt = float(self.model.opt.timestep)
        self.tau_max = np.abs(self.model.actuator_ctrlrange[:, 1]).copy()
        if q0 is None:
            key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "ready")
            q0 = self.model.key_qpos[key] if key >= 0 else np.zeros(self.model.nq)
        self.data.qpos[:] = q0
        if qd0 is not None:
            self.data.qvel[:] = qd0
        mujoco.mj_forward(self.model, self.data)
        self.saturated = np.zeros(self.n, dtype=bool)  # which joints the last write clipped
        self.applied = np.zeros(self.n)  # the torque actually applied by the last write

    def read(self) -> JointState:
        d = self.data
        return JointState(t=float(d.time), q=d.qpos.copy(), qd=d.qvel.copy())

    def write(self, tau: np.ndarray) -> None:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"plant: torque must be {self.n} finite values, got {tau!r}")
        np.clip(tau, -self.tau_max, self.tau_max, out=self.applied)
        np.not_equal(self.applied, tau, out=self.saturated)
        self.data.ctrl[:] = self.applied

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)
