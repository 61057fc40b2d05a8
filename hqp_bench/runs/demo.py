"""The built-in demo: a 2-task reach (EE pose ≺ posture) on the simulated Panda, headless."""

from __future__ import annotations

import numpy as np

from hqp_bench.control.controller import Controller
from hqp_bench.runs.metrics import compute
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.runs.sim import run
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.signals.trace import Trace
from hqp_bench.trajectory import Quintic


def reach_demo(offset=(0.1, 0.0, 0.0), move_time: float = 1.0, duration: float = 2.0,
               backend: str = "proxsuite", core: str = "compiled",
               reflexes: bool = True) -> Trace:
    """The flange moves ``offset`` (m, world frame) in ``move_time`` s; posture held below it.
    ``reflexes=False``: the drives only saturate (a reach of 10 cm in 0.2 s or less starts
    with a torque step that trips the Panda's torque-rate reflex)."""
    robot = RobotModel.from_xml()
    plant = MujocoPlant(drives=None if reflexes else PANDA_LIMITS.with_changes(reflexes=()))
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic(offset, 0.0, move_time))
    posture = PostureTask("posture", kp=100.0)
    controller = Controller(robot, [ee, posture], ["ee", "posture"], backend=backend,
                            core=core)
    return run(plant, controller, duration, ee_task="ee")


def summarise(trace: Trace) -> str:
    m = compute(trace)
    err = np.linalg.norm(trace.ee_pos - trace.ee_target, axis=1)
    lines = [
        f"ticks                 {m.ticks} ({m.duration:.2f} s at {1 / trace.dt:.0f} Hz)",
        f"EE error final / max  {err[-1] * 1e3:.4f} mm / {err.max() * 1e3:.4f} mm",
        f"EE travel             {np.linalg.norm(trace.ee_pos[-1] - trace.ee_pos[0]) * 1e3:.1f} mm",
        f"peak |tau| per joint  {np.array2string(np.array(m.peak_torque_per_joint), precision=2)} Nm",
        f"max per-tick dtau     {m.max_dtau:.4f} Nm",
        f"QPs per tick          {m.qp_per_tick_mean:.2f} mean, {m.qp_per_tick_max} max",
        f"controller time       {m.tick_mean_s * 1e3:.3f} ms mean, {m.tick_p99_s * 1e3:.3f} ms p99",
        f"solver failures       {m.solver_failures}",
    ]
    return "\n".join(lines)
