"""The 2 kHz loop: plant.read -> controller.step -> plant.write -> plant.step.

Per-tick data go into a preallocated :class:`~hqp_bench.trace.Trace`; nothing in the loop does
I/O. A Ctrl-C (KeyboardInterrupt) or an exception ends the loop early: the trace keeps every
tick recorded so far and says why it stopped.
"""

from __future__ import annotations

import gc
from typing import Callable

import mujoco

from hqp_bench.controller import Controller
from hqp_bench.plant import MujocoPlant, Plant
from hqp_bench.tasks.singularity import manipulability
from hqp_bench.trace import Trace

TickHook = Callable[[int, float, Trace], None]


def run(plant: Plant, controller: Controller, duration: float, ee_task: str | None = None,
        ee_site: str = "ee", on_tick: TickHook | None = None,
        progress_every: int = 2000) -> Trace:
    """Run ``duration`` seconds of closed loop; returns the trace (truncated if interrupted).

    ``on_tick(i, t, trace)`` is called every ``progress_every`` ticks with the ticks ``< i``
    complete in ``trace`` (progress bars, batched recording: never inside the control step).
    """
    n_ticks = int(round(duration / plant.dt))
    robot = controller.robot
    trace = Trace(joint_names=list(robot.joint_names), task_names=controller.diagnostic_names,
                  capacity=n_ticks, dt=plant.dt)
    ee = controller.tasks.get(ee_task) if ee_task else None
    saturated = getattr(plant, "saturated", None)
    applied = getattr(plant, "applied", None)
    try:
        sid: int | None = robot.site_id(ee_site)
    except KeyError:
        sid = None  # a model without that site: no end-effector diagnostics (NaN in the trace)
    site_xpos, site_xmat = robot.data.site_xpos, robot.data.site_xmat
    i = 0
    # Everything allocated so far (model, buffers, modules) is moved out of the collector's
    # reach: its full collections stay short and do not show up as slow ticks.
    frozen = gc.get_freeze_count() == 0  # nested runs: the outer one froze already
    if frozen:
        gc.freeze()
    try:
        for i in range(n_ticks):
            state = plant.read()
            out = controller.step(state.t, state.q, state.qd)
            plant.write(out.tau)
            plant.step()
            trace.record(i, state.t, state.q, state.qd, out,
                         applied if applied is not None else out.tau,
                         bool(saturated.any()) if saturated is not None else False)
            trace.min_obstacle_distance[i] = out.min_obstacle_distance
            # Kinematic diagnostics from the controller's model (already at the measured state).
            if sid is not None:
                trace.ee_pos[i] = site_xpos[sid]
                mujoco.mju_mat2Quat(trace.ee_quat[i], site_xmat[sid])
            if ee is not None and hasattr(ee, "target_pos"):
                trace.ee_target[i] = ee.target_pos
                R_ref = getattr(ee, "R_ref", None)  # the held target orientation (FrameTask)
                if R_ref is not None:
                    mujoco.mju_mat2Quat(trace.ee_target_quat[i], R_ref.ravel())
                trace.manipulability[i] = manipulability(robot.site_jacobian(ee_site))
            if on_tick is not None and (i + 1) % progress_every == 0:
                on_tick(i + 1, state.t, trace)
    except KeyboardInterrupt:
        trace.interrupted = True
        trace.error = f"interrupted at tick {i}"
    except Exception as exc:  # keep what was recorded; the caller reports the error
        trace.error = f"{type(exc).__name__} at t={i * plant.dt:.4f} s: {exc}"
    finally:
        if frozen:
            gc.unfreeze()
    trace.events = list(controller.events)
    return trace.truncated()


__all__ = ["run", "manipulability", "MujocoPlant"]
