"""The 2 kHz loop: plant.read -> controller.step -> plant.write -> plant.step.

Per-tick data go into a preallocated :class:`~hqp_bench.signals.trace.Trace`; nothing in the loop does
I/O. Every ``batch_ticks`` ticks the completed rows are handed to the run's listeners
(:class:`~hqp_bench.signals.trace.TraceListener`: recorder, progress bar, live viewer), between two
ticks. A Ctrl-C (KeyboardInterrupt) or an exception ends the loop early: the trace keeps every
tick recorded so far and says why it stopped, and the listeners are closed with it.

By default the simulation is unpaced and every torque drives the tick it was computed for (the
deterministic simulation the goldens check). With a :class:`~hqp_bench.runs.realtime.Pacing`
(``pacing=WallClock(dt)`` for ``--realtime``, or injected step times in tests) steps are
released on the wall clock and a step that misses its 0.5 ms deadline makes the drives hold
the previous torque (docs/plant.md, :mod:`hqp_bench.runs.realtime`).
"""

from __future__ import annotations

import gc
import time
from typing import Sequence

import mujoco
import numpy as np

from hqp_bench.arrays import any_true
from hqp_bench.control.controller import Controller
from hqp_bench.model.plant import MujocoPlant, Plant
from hqp_bench.kernels.build import mujoco_at
from hqp_bench.runs.realtime import Pacing, ticks_late
from hqp_bench.limits.singularity import manipulability
from hqp_bench.signals.trace import Trace, TraceListener
from hqp_bench.tasks.base import TracksSiteTarget

# Ticks per hand-off to the listeners (0.2 s simulated). The recorder encodes each batch in its
# process while the loop goes on, but the run's end waits for the last batch: with 2000-tick
# batches that tail was 60-110 ms (about 30 µs of zstd encoding per tick), 8-11 µs per tick of
# a 5 s run. A hand-off costs the loop 20-40 µs, under 0.1 µs per tick.
BATCH_TICKS = 400


def run(plant: Plant, controller: Controller, duration: float, ee_task: str | None = None,
        ee_site: str = "ee", progress_every: int = BATCH_TICKS,
        listeners: Sequence[TraceListener] = (),
        pacing: Pacing | None = None) -> Trace:
    """Run ``duration`` seconds of closed loop; returns the trace (truncated if interrupted).

    ``listeners`` get ``start``, the completed rows every ``progress_every`` ticks and ``close``
    (see :class:`~hqp_bench.signals.trace.TraceListener`), always between ticks, never inside the
    control step. ``pacing``: see the module.
    """
    n_ticks = int(round(duration / plant.dt))
    robot = controller.robot
    shared = any(getattr(lst, "needs_shared_trace", False) for lst in listeners)
    trace = Trace(joint_names=list(robot.joint_names), task_names=controller.diagnostic_names,
                  capacity=n_ticks, dt=plant.dt, shared=shared)
    # the controller's events and the plant's (its drives' reflexes), merged in time order at
    # every hand-off and at the end (an append-only list: listeners send what is new)
    sources = [controller.events]
    if isinstance(getattr(plant, "events", None), list):
        sources.append(plant.events)
    merged = [0] * len(sources)
    trace.events = []

    def sync_events() -> None:
        new = []
        for s, src in enumerate(sources):
            new.extend(src[merged[s]:])
            merged[s] = len(src)
        new.sort(key=lambda ev: ev.t)  # stable: the controller's event first at a tie
        trace.events.extend(new)
    ee = controller.tasks.get(ee_task) if ee_task else None
    saturated = getattr(plant, "saturated", None)
    applied = getattr(plant, "applied", None)
    try:
        sid: int | None = robot.site_id(ee_site)
    except KeyError:
        sid = None  # a model without that site: no end-effector diagnostics (NaN in the trace)
    # the EE site's rows of the model's data, and the model and data, kept (MjData builds a
    # new view at every attribute access and index)
    if sid is not None:
        site_xpos, site_xmat = robot.data.site_xpos[sid], robot.data.site_xmat[sid]
    model, data = robot.model, robot.data
    tracks_target = isinstance(ee, TracksSiteTarget)
    ee_sid = robot.site_id(ee_site) if tracks_target else -1
    jac = np.zeros((6, robot.n))  # the EE site's Jacobian, for the manipulability column
    jac_p, jac_r = jac[:3], jac[3:]
    jac_work = np.empty((6, 6))  # the manipulability's J Jᵀ
    held = [None, np.zeros(4)]  # the target orientation last converted, and its quaternion
    kernel = controller.rows_kernel  # the compiled core's row assembly when it runs it, else None
    # the compiled core takes the EE quaternion, J and the manipulability in one call, calling
    # the same MuJoCo functions (the site's J only when the column is filled)
    site_jac = jac if tracks_target else np.zeros((0, robot.n))

    def diagnostics(i: int) -> None:
        """The rest of row i: the kinematic diagnostics from the controller's model (at the
        state the step of tick i measured)."""
        if sid is not None:
            trace.ee_pos[i] = site_xpos
            if kernel is not None:
                w = kernel.site_diagnostics(mujoco_at, robot.handles, sid, i, site_xmat,
                                            trace.ee_quat, site_jac, jac_work)
                if tracks_target:
                    trace.manipulability[i] = w
            else:
                mujoco.mju_mat2Quat(trace.ee_quat[i], site_xmat)
        if tracks_target:
            trace.ee_target[i] = ee.target_pos
            R_ref = ee.target_rotation  # the held target orientation (None: position only)
            if R_ref is not None:
                if R_ref is not held[0]:  # a task holds one array until it starts again
                    mujoco.mju_mat2Quat(held[1], R_ref.ravel())
                    held[0] = R_ref
                trace.ee_target_quat[i] = held[1]
            if kernel is None:  # (a tracked target has the site: sid is set)
                mujoco.mj_jacSite(model, data, jac_p, jac_r, ee_sid)
                trace.manipulability[i] = manipulability(jac, kernel, jac_work)

    sent = 0  # rows handed to the listeners

    def hand_off(stop: int) -> None:
        nonlocal sent
        sync_events()
        for lst in listeners:
            lst.rows(trace, sent, stop)
        sent = stop

    started: list[TraceListener] = []
    try:  # a listener that cannot start (a recording that cannot be opened) ends the run here
        for lst in listeners:
            lst.start(trace)
            started.append(lst)
    except BaseException:
        _close(started, trace, 0)
        raise
    i = 0
    t_wall = time.perf_counter()
    # Everything allocated so far (model, buffers, modules) is moved out of the collector's
    # reach: its full collections stay short and do not show up as slow ticks.
    frozen = gc.get_freeze_count() == 0  # nested runs: the outer one froze already
    if frozen:
        gc.freeze()
    try:
        if pacing is None:
            loop_time = trace.loop_time
            t_tick = time.perf_counter()
            for i in range(n_ticks):
                state = plant.read()
                out = controller.step(state.t, state.q, state.qd)
                plant.write(out.tau)
                plant.step()
                trace.record(i, state.t, state.q, state.qd, out,
                             applied if applied is not None else out.tau,
                             any_true(saturated) if saturated is not None else False)
                diagnostics(i)
                if (i + 1) % progress_every == 0:
                    hand_off(i + 1)
                now = time.perf_counter()
                loop_time[i] = now - t_tick
                t_tick = now
        else:
            _paced(plant, controller, trace, n_ticks, pacing, diagnostics, hand_off,
                   progress_every, applied, saturated)
    except KeyboardInterrupt:
        trace.interrupted = True
        trace.error = f"interrupted at tick {i if pacing is None else trace.n_ticks}"
    except Exception as exc:  # keep what was recorded; the caller reports the error
        i = i if pacing is None else trace.n_ticks
        trace.error = f"{type(exc).__name__} at t={i * plant.dt:.4f} s: {exc}"
    finally:
        if frozen:
            gc.unfreeze()
        sync_events()
        try:
            _close(started, trace, sent)
        finally:
            trace.wall_time = time.perf_counter() - t_wall
    return trace.truncated()


def _close(listeners: list[TraceListener], trace: Trace, sent: int) -> None:
    """Hand the last rows to every started listener and close it, even if one fails or a
    signal arrives meanwhile (the first such exception is raised after all are closed)."""
    pending: BaseException | None = None
    for lst in listeners:
        try:
            if trace.n_ticks > sent:
                lst.rows(trace, sent, trace.n_ticks)
        except BaseException as exc:  # noqa: BLE001
            pending = pending or exc
        try:
            lst.close(trace, trace.interrupted, trace.error)
        except BaseException as exc:  # noqa: BLE001
            pending = pending or exc
    if pending is not None:
        raise pending


def _paced(plant: Plant, controller: Controller, trace: Trace, n_ticks: int, pacing: Pacing,
           diagnostics, hand_off, batch: int, applied, saturated) -> None:
    """The loop with deadlines. A step released at tick j whose torque is late by m ticks
    (:func:`~hqp_bench.runs.realtime.ticks_late`) leaves ticks j..j+m-1 on the held torque and
    drives tick j+m; the next step is released at tick j+m+1, or later if the controller
    wakes up later (ticks without a step hold too). ``deadline_missed`` marks the ticks on
    which the drives held the previous torque."""
    held = np.zeros(plant.n)  # what the drives hold before the first torque arrives
    j = 0  # the next tick to simulate
    next_hand_off = batch

    def tick(i: int, command: np.ndarray, missed: bool, out=None, state=None) -> None:
        if state is None:
            state = plant.read()
        plant.write(command)
        plant.step()
        tau_applied = applied if applied is not None else command
        sat = any_true(saturated) if saturated is not None else False
        if out is not None:
            trace.record(i, state.t, state.q, state.qd, out, tau_applied, sat)
            trace.tau[i] = command
            diagnostics(i)
        else:
            trace.record_without_step(i, state.t, state.q, state.qd, command, tau_applied, sat)
        trace.deadline_missed[i] = missed

    misses = getattr(pacing, "misses", None)  # (realtime.MissCauses: why ticks were held)
    while j < n_ticks:
        cur = pacing.release(j)
        for i in range(j, min(cur, n_ticks)):  # slept through: no step, the drives hold
            tick(i, held, True)
        if cur >= n_ticks:
            if misses is not None:
                misses.add(slept=n_ticks - j)
            break
        state = plant.read()
        out = controller.step(state.t, state.q, state.qd)
        step_time = pacing.step_time(cur, out.solve_time)
        late = ticks_late(step_time, plant.dt)
        stop = min(cur + late + 1, n_ticks)
        if misses is not None:  # the step's own time: what it took less the wake-up lateness
            misses.add(slept=cur - j, step_late=stop - cur - (1 if cur + late < n_ticks else 0),
                       solve_time=step_time - getattr(pacing, "wake_late", 0.0), dt=plant.dt)
        for i in range(cur, stop):
            if i == cur + late:
                tick(i, out.tau, False, out if i == cur else None, state if i == cur else None)
            else:
                tick(i, held, True, out if i == cur else None, state if i == cur else None)
        if cur + late < n_ticks:
            held = np.array(out.tau, dtype=float)
        j = cur + late + 1
        if j >= next_hand_off:
            hand_off(min(j, n_ticks))
            next_hand_off = (j // batch + 1) * batch


__all__ = ["run", "manipulability", "MujocoPlant"]
