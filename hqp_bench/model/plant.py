"""The plant: a hardware-like interface (read q, q̇; write τ; advance one tick).

The controller talks to a :class:`Plant` exactly as it would to an EtherCAT drive chain, so it
could drive a real robot unchanged. :class:`MujocoPlant` is the simulated Panda at 2 kHz: it
saturates torque at the actuator limits, as a drive would, and reports when it did.

Optional realism (all off by default; see ``docs/plant.md``): Gaussian measurement noise on
``q``/``q̇`` from a seeded generator, a measurement delay of a whole number of ticks, the
identified Panda joint friction (Gaz et al., RA-L 2019) and timed external pushes on bodies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Protocol

import mujoco
import numpy as np

from hqp_bench.arrays import all_finite, clip_into
from hqp_bench.model.robot import DEFAULT_MODEL, load_model

# Identified Panda joint friction (Gaz et al., RA-L 2019), one value per joint:
#   τ_f(q̇) = φ1 / (1 + exp(-φ2 (q̇ + φ3))) - φ1 / (1 + exp(-φ2 φ3))
# τ_f is the torque the motor must supply to overcome friction (τ = M q̈ + h + τ_f).
FRICTION_PHI1 = np.array([0.546, 0.872, 0.641, 1.279, 0.839, 0.303, 0.565])  # Nm
FRICTION_PHI2 = np.array([5.12, 9.07, 10.14, 5.59, 8.35, 17.13, 10.34])  # s/rad
FRICTION_PHI3 = np.array([0.0395, 0.0259, -0.0461, 0.0362, 0.0262, -0.0210, 0.0036])  # rad/s

QD_NOISE_RATIO = 10.0  # default velocity-noise std (rad/s) per rad of position-noise std


def panda_friction(qd: np.ndarray) -> np.ndarray:
    """The identified friction torque τ_f(q̇) (Nm) of the 7 Panda joints at velocities ``qd``.

    Zero at rest, increasing in q̇ and of the sign of q̇; for large |q̇| it tends to
    ``φ1 (1 - 1/(1 + exp(-φ2 φ3)))`` (about ``φ1/2``) for q̇ > 0 and to
    ``-φ1/(1 + exp(-φ2 φ3))`` for q̇ < 0. The plant applies ``-τ_f`` (friction opposes motion).
    """
    qd = np.asarray(qd, dtype=float)
    if qd.shape[-1:] != (7,):
        raise ValueError(f"panda_friction: needs 7 joint velocities, got shape {qd.shape}")
    p1, p2, p3 = FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3
    # 1/(1+exp(-x)) written with tanh: no overflow for large |q̇|
    return p1 * (0.5 * (1.0 + np.tanh(0.5 * p2 * (qd + p3)))) - p1 / (1.0 + np.exp(-p2 * p3))


@dataclass(frozen=True)
class JointState:
    """One measurement: time since start (s), joint positions (rad), velocities (rad/s)."""

    t: float
    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class Push:
    """An external force ``force`` (N, world frame) on body ``body``'s centre of mass,
    active during ``[t, t + duration)`` (s)."""

    t: float
    duration: float
    body: str
    force: tuple[float, float, float]


class Plant(Protocol):
    """What the control loop needs from a robot, simulated or real."""

    n: int
    dt: float

    def read(self) -> JointState: ...

    def write(self, tau: np.ndarray) -> None: ...

    def step(self) -> None: ...


def _as_push(p: Any, i: int) -> Push:
    """A :class:`Push` from a Push, an object with the same attributes (``PushSpec``), a
    mapping or a ``(t, duration, body, force)`` tuple."""
    if isinstance(p, Push):
        return p
    try:
        if isinstance(p, dict):
            t, dur, body, force = p["t"], p["duration"], p["body"], p["force"]
        elif hasattr(p, "body"):
            t, dur, body, force = p.t, p.duration, p.body, p.force
        else:
            t, dur, body, force = p
    except (KeyError, TypeError, ValueError, AttributeError):
        raise ValueError(f"plant: pushes[{i}] must be (t, duration, body, force), "
                         f"got {p!r}") from None
    force = np.asarray(force, dtype=float)
    t, dur = float(t), float(dur)
    if force.shape != (3,) or not np.all(np.isfinite(force)):
        raise ValueError(f"plant: pushes[{i}].force must be 3 finite values (N), got {force!r}")
    if not (math.isfinite(t) and t >= 0 and math.isfinite(dur) and dur > 0):
        raise ValueError(f"plant: pushes[{i}] needs t >= 0 and duration > 0 (s), got t={t}, "
                         f"duration={dur}")
    return Push(t, dur, str(body), (float(force[0]), float(force[1]), float(force[2])))


class MujocoPlant:
    """The simulated arm: one ``mj_step`` per 0.5 ms tick, torque saturated at the drive limits.

    ``noise_std`` (rad): std of the Gaussian noise added to the measured ``q``; ``noise_std_qd``
    (rad/s, default ``10 * noise_std``) the same on ``q̇``; drawn once per tick from
    ``numpy.random.default_rng(noise_seed)``. ``delay_ticks``: ``read()`` returns the true
    ``q``/``q̇`` of that many ticks ago (the initial state until there are enough ticks), with
    the current time. ``friction``: apply ``-τ_f(q̇)`` of :func:`panda_friction` (7-joint Panda
    only). ``pushes``: :class:`Push` (or ``PushSpec``, mapping, tuple) forces on bodies.
    """

    def __init__(self, model: mujoco.MjModel | str | Path = DEFAULT_MODEL,
                 q0: np.ndarray | None = None, qd0: np.ndarray | None = None,
                 noise_std: float = 0.0, noise_seed: int = 0, delay_ticks: int = 0,
                 friction: bool = False, pushes: Iterable[Any] = (),
                 noise_std_qd: float | None = None) -> None:
        self.model = load_model(model) if isinstance(model, (str, Path)) else model
        self.data = mujoco.MjData(self.model)
        # kept: MjData builds a new view at every attribute access
        self._ctrl, self._qpos, self._qvel = self.data.ctrl, self.data.qpos, self.data.qvel
        self.n = self.model.nu
        self.dt = float(self.model.opt.timestep)
        if not (math.isfinite(self.dt) and self.dt > 0):  # 0 would divide, < 0 run backwards
            raise ValueError(f"plant: the model's timestep must be > 0 s, got {self.dt:g}")
        # the drives' limits, read-only (their negation is kept for the saturation)
        self._tau_max = np.abs(self.model.actuator_ctrlrange[:, 1])
        self._tau_min = -self._tau_max
        self._tau_max.flags.writeable = self._tau_min.flags.writeable = False
        if q0 is None:
            key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "ready")
            q0 = self.model.key_qpos[key] if key >= 0 else np.zeros(self.model.nq)
        self.data.qpos[:] = q0
        if qd0 is not None:
            self.data.qvel[:] = qd0
        mujoco.mj_forward(self.model, self.data)
        self.saturated = np.zeros(self.n, dtype=bool)  # which joints the last write clipped
        self.applied = np.zeros(self.n)  # the torque actually applied by the last write

        # ---- measurement noise
        noise_std = float(noise_std)
        noise_std_qd = QD_NOISE_RATIO * noise_std if noise_std_qd is None else float(noise_std_qd)
        for name, v in (("noise_std", noise_std), ("noise_std_qd", noise_std_qd)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"plant: {name} must be a finite number >= 0, got {v}")
        self.noise_std = noise_std
        self.noise_std_qd = noise_std_qd
        self.noise_seed = int(noise_seed)
        self._rng = np.random.default_rng(self.noise_seed)

        # ---- measurement delay: ring buffer of the true (q, q̇) of the last delay_ticks+1 ticks
        if isinstance(delay_ticks, bool) or int(delay_ticks) != delay_ticks or delay_ticks < 0:
            raise ValueError(f"plant: delay_ticks must be an integer >= 0, got {delay_ticks!r}")
        self.delay_ticks = int(delay_ticks)
        self.tick = 0  # ticks stepped since construction
        self._buf_q = np.tile(self.data.qpos, (self.delay_ticks + 1, 1))
        self._buf_qd = np.tile(self.data.qvel, (self.delay_ticks + 1, 1))
        self._meas: tuple[int, JointState] | None = None  # the noisy sample of this tick

        # ---- joint friction
        self.friction = bool(friction)
        if self.friction and self.model.nv != 7:
            raise ValueError(f"plant: friction=True uses the identified 7-joint Panda model; "
                             f"this model has nv={self.model.nv} joints")
        self.friction_force = np.zeros(self.model.nv)  # generalized force applied, -τ_f(q̇)

        # ---- external pushes: (first tick, end tick (exclusive), body id, force)
        self.pushes = [_as_push(p, i) for i, p in enumerate(pushes)]
        self._pushes = []
        for i, p in enumerate(self.pushes):
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, p.body)
            if bid <= 0:  # -1 unknown, 0 the world
                names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
                         for b in range(1, self.model.nbody)]
                raise ValueError(f"plant: pushes[{i}].body: unknown body {p.body!r} "
                                 f"(bodies: {', '.join(names)})")
            k0 = math.ceil(p.t / self.dt - 1e-9)
            k1 = math.ceil((p.t + p.duration) / self.dt - 1e-9)
            self._pushes.append((k0, k1, bid, np.array(p.force)))
        self.push_active = False  # whether a push acted during the last step

    @property
    def tau_max(self) -> np.ndarray:
        """The drives' torque limits (Nm, read-only): ``write`` saturates at ``±tau_max``."""
        return self._tau_max

    # ------------------------------------------------------------------ interface
    def read(self) -> JointState:
        d = self.data
        if self.delay_ticks == 0 and self.noise_std == 0.0 and self.noise_std_qd == 0.0:
            return JointState(d.time, self._qpos.copy(), self._qvel.copy())  # (t, q, q̇)
        if self._meas is not None and self._meas[0] == self.tick:
            st = self._meas[1]  # one sample per bus cycle: reading twice gives the same sample
            return JointState(st.t, st.q.copy(), st.qd.copy())
        if self.delay_ticks == 0:
            q, qd = d.qpos.copy(), d.qvel.copy()
        else:
            slot = (self.tick - self.delay_ticks) % (self.delay_ticks + 1)
            q, qd = self._buf_q[slot].copy(), self._buf_qd[slot].copy()
        if self.noise_std > 0.0:
            q += self._rng.normal(0.0, self.noise_std, q.shape)
        if self.noise_std_qd > 0.0:
            qd += self._rng.normal(0.0, self.noise_std_qd, qd.shape)
        st = JointState(t=float(d.time), q=q, qd=qd)
        self._meas = (self.tick, st)
        return JointState(st.t, q.copy(), qd.copy())

    def true_state(self) -> JointState:
        """The simulation's exact current state (no noise, no delay): for tests and metrics."""
        d = self.data
        return JointState(t=float(d.time), q=d.qpos.copy(), qd=d.qvel.copy())

    def write(self, tau: np.ndarray) -> None:
        if type(tau) is not np.ndarray or tau.dtype != np.float64:
            tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not all_finite(tau):
            raise ValueError(f"plant: torque must be {self.n} finite values, got {tau!r}")
        clip_into(tau, self._tau_min, self._tau_max, out=self.applied)
        np.not_equal(self.applied, tau, out=self.saturated)
        self._ctrl[:] = self.applied

    def step(self) -> None:
        m, d = self.model, self.data
        if self.friction:
            self.friction_force[:] = -panda_friction(d.qvel)
            d.qfrc_applied[:] = self.friction_force
        if self._pushes:
            d.xfrc_applied[:] = 0.0
            active = False
            for k0, k1, bid, force in self._pushes:
                if k0 <= self.tick < k1:
                    d.xfrc_applied[bid, :3] += force
                    active = True
            self.push_active = active
        mujoco.mj_step(m, d)
        self.tick += 1
        if self.delay_ticks:
            slot = self.tick % (self.delay_ticks + 1)
            self._buf_q[slot] = d.qpos
            self._buf_qd[slot] = d.qvel


__all__ = ["JointState", "MujocoPlant", "Plant", "Push", "panda_friction", "FRICTION_PHI1",
           "FRICTION_PHI2", "FRICTION_PHI3"]
