"""The plant: a hardware-like interface (read q, q̇; write τ; advance one tick).

The controller talks to a :class:`Plant` exactly as it would to an EtherCAT drive chain, so it
could drive a real robot unchanged. :class:`MujocoPlant` is the simulated arm at 2 kHz behind
its drives (:mod:`hqp_bench.model.drives`): they saturate torque at the actuator limits and
report when they did, and a command that breaks a checked limit (torque rate, velocity) trips
a reflex: the drives stop applying torque and the arm is braked, as on the real robot.

Optional realism (all off by default; see ``docs/plant.md``): Gaussian measurement noise on
``q``/``q̇`` from a seeded generator, a measurement delay of a whole number of ticks, the
identified Panda joint friction (Gaz et al., RA-L 2019) and timed external pushes on bodies.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Protocol

import mujoco
import numpy as np

from hqp_bench.kernels.build import mujoco_at
from hqp_bench.kernels.mujoco_c import handles as c_handles
from hqp_bench.model.drives import DriveLimits, Drives, DriveState
from hqp_bench.model.robot import DEFAULT_MODEL, load_model
from hqp_bench.robots import RobotDescription, robot_of_model
from hqp_bench.robots.description import mjcf_model_name
from hqp_bench.robots.panda import FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3, panda_friction

QD_NOISE_RATIO = 10.0  # default velocity-noise std (rad/s) per rad of position-noise std
# The closed brakes: MuJoCo's dry joint friction (dof_frictionloss) at the brake torque, with a
# stiff constraint (time constant 1 ms = 2 ticks, the smallest MuJoCo allows at dt = 0.5 ms;
# impedance 0.99) so that a braked arm holds against gravity: it creeps < 0.5 mrad/s (the
# default constraint, 20 ms, let the Panda's elbow creep at 0.09 rad/s).
BRAKE_SOLREF = (0.001, 1.0)
BRAKE_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
_FAULT = DriveState.FAULT  # (a global: an Enum member's lookup costs 0.1 µs a tick)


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
    the current time. ``friction``: apply ``-τ_f(q̇)`` of the robot's identified friction
    (the Panda's :func:`panda_friction`). ``pushes``: :class:`Push` (or ``PushSpec``, mapping,
    tuple) forces on bodies. ``robot``: the arm's description (default: the registered one
    of the model's MJCF name, :func:`~hqp_bench.robots.robot_of_model`). ``drives``: the
    drives' limits and reflexes (default: the robot's profile; without a robot, torque
    saturation at the actuator limits only).
    """

    def __init__(self, model: mujoco.MjModel | str | Path = DEFAULT_MODEL,
                 q0: np.ndarray | None = None, qd0: np.ndarray | None = None,
                 noise_std: float = 0.0, noise_seed: int = 0, delay_ticks: int = 0,
                 friction: bool = False, pushes: Iterable[Any] = (),
                 noise_std_qd: float | None = None, robot: RobotDescription | None = None,
                 drives: DriveLimits | None = None) -> None:
        self.model = load_model(model) if isinstance(model, (str, Path)) else model
        self.data = mujoco.MjData(self.model)
        # kept: MjData builds a new view at every attribute access
        self._ctrl, self._qpos, self._qvel = self.data.ctrl, self.data.qpos, self.data.qvel
        self.n = self.model.nu
        self.dt = float(self.model.opt.timestep)
        if not (math.isfinite(self.dt) and self.dt > 0):  # 0 would divide, < 0 run backwards
            raise ValueError(f"plant: the model's timestep must be > 0 s, got {self.dt:g}")
        self.robot = robot if robot is not None else robot_of_model(self.model)
        # the drives' limits (the torque limits kept read-only: tau_max)
        if drives is None:
            drives = (self.robot.limits if self.robot is not None else
                      DriveLimits(torque=tuple(np.abs(self.model.actuator_ctrlrange[:, 1]))))
        if drives.n != self.n:
            raise ValueError(f"plant: the drive limits are for {drives.n} joints, the model "
                             f"has {self.n} actuators")
        joints = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT,
                                    int(self.model.actuator_trnid[a, 0])) or f"joint{a + 1}"
                  for a in range(self.n)]
        self.drives = Drives(drives, joints, self.dt)
        self.events = self.drives.events  # the drives' reflex and power-off events
        self._tau_max = np.asarray(drives.torque, dtype=float)
        self._tau_max.flags.writeable = False
        self._qacc = self.data.qacc
        # the compiled plant kernel when the drives use it: mj_step at its address with the
        # model's and data's C handles (hqp_bench.kernels.mujoco_c), made after a first step
        # of the model through the bindings (step), while the arena has room
        self._kernel = self.drives.kernel
        self._hd: np.ndarray | None = None
        self._arena_half = int(self.model.narena) // 2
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
        self._friction = self.robot.friction if self.robot is not None else None
        if self.friction and self._friction is None:
            raise ValueError(f"plant: friction=True needs a robot with identified joint "
                             f"friction (the Panda); this model ({mjcf_model_name(self.model)!r}, "
                             f"nv={self.model.nv} joints) has none")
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

    def _close_brakes(self) -> None:
        """The fault reaction: the power stage off (no motor torque) and the brakes closed,
        as dry joint friction of the brake torque (:data:`BRAKE_SOLREF`). The model is copied
        first: the caller's model keeps its own friction."""
        self.model = m = copy.copy(self.model)
        m.dof_frictionloss[:] = self.drives.brake_torque
        m.dof_solref[:] = BRAKE_SOLREF
        m.dof_solimp[:] = BRAKE_SOLIMP
        self._ctrl[:] = 0.0
        self._hd = None  # the braked model's first step through the bindings, too
        self.drives.power_off(float(self.data.time))

    @property
    def powered_off(self) -> bool:
        """Whether a reflex has switched the drives off (the arm is braked)."""
        return self.drives.state is DriveState.POWERED_OFF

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

    def _step_handles(self) -> np.ndarray:
        """``[mjModel*, mjData*, nv]`` of the model and data ``step`` steps: the data's own
        model, or the braked copy of it (:meth:`_close_brakes`: the same sizes)."""
        m, d = self.model, self.data
        if d.model._address == m._address:
            return c_handles(m, d)
        return np.array([m._address, d._address, m.nv], dtype=np.int64)

    def _time(self) -> float:
        return float(self.data.time)

    def write(self, tau: np.ndarray) -> None:
        """Hand the drives the command ``tau`` (n finite values, Nm): they clip it at the
        torque limits (``applied``, ``saturated``), check it and apply it, or refuse it after
        a reflex (:meth:`~hqp_bench.model.drives.Drives.write`: one compiled call)."""
        if type(tau) is not np.ndarray or tau.dtype != np.float64:
            tau = np.asarray(tau, dtype=float)
        if self.drives.write(tau, self._qvel, self._qacc, self.applied, self.saturated,
                             self._ctrl, self._time) is None:
            raise ValueError(f"plant: torque must be {self.n} finite values, got {tau!r}")

    def step(self) -> None:
        """One tick: the fault reaction if a reflex tripped, friction and pushes if any, then
        ``mj_step``: from the compiled plant kernel at its address, without the bindings'
        conversions, after a first step through the bindings (of the model and of its braked
        copy) and while the most of the arena any step used is at most half of it. A MuJoCo
        error inside a kernel call would end the process (the bindings make it a
        ``FatalError``): an error of the model itself shows on that first step; the one
        error of a step's state we know of is an arena overflow (``mj_stackAlloc: out of
        memory``), which would now need a step to use more than twice what any step used
        before. A state that is not finite is no error: MuJoCo warns and resets the data, in
        either call."""
        if self.drives.machine.state is _FAULT:
            self._close_brakes()
        m, d = self.model, self.data
        if self.friction:
            self.friction_force[:] = -self._friction(d.qvel)
            d.qfrc_applied[:] = self.friction_force
        if self._pushes:
            d.xfrc_applied[:] = 0.0
            active = False
            for k0, k1, bid, force in self._pushes:
                if k0 <= self.tick < k1:
                    d.xfrc_applied[bid, :3] += force
                    active = True
            self.push_active = active
        hd = self._hd
        if hd is not None and d.maxuse_arena <= self._arena_half:
            self._kernel.plant_step(mujoco_at, hd)
        else:
            mujoco.mj_step(m, d)
            if hd is None and self._kernel is not None:
                self._hd = self._step_handles()
        self.tick += 1
        if self.delay_ticks:
            slot = self.tick % (self.delay_ticks + 1)
            self._buf_q[slot] = d.qpos
            self._buf_qd[slot] = d.qvel


__all__ = ["JointState", "MujocoPlant", "Plant", "Push", "panda_friction", "FRICTION_PHI1",
           "FRICTION_PHI2", "FRICTION_PHI3"]
