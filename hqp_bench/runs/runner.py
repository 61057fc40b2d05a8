"""Run scenarios headlessly: build, simulate, record to MCAP, summarise.

``run_scenario`` is what ``hqp-bench run`` and ``make run`` call. The recording is written in
batches while the loop runs, by an MCAP recorder in a child process that reads the rows from
the trace's shared memory (:class:`~hqp_bench.runs.listeners.ProcessListener`: the loop's hand-off
is a few indices, and the encoding never competes with the controller for the GIL). It is
always finished — also on Ctrl-C, SIGTERM or an exception — so the file is readable up to the
last batch. Other listeners plug in the same way (``listeners=``, or ``add_listeners=`` for
one made from the built scenario: the CLI's live viewer). The runner imports no viewer.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from hqp_bench.control.priority import PriorityViolation
from hqp_bench.control.reference_use import ReferenceUse
from hqp_bench.machine import host_state
from hqp_bench.runs import metrics as metrics_mod
from hqp_bench.scenario.build import Built, build
from hqp_bench.io.files import check_output_file
from hqp_bench.runs.listeners import ProcessListener
from hqp_bench.runs.realtime import Pacing, RealtimeReport, WallClock, realtime_report
from hqp_bench.io.record import McapRecorder, provenance
from hqp_bench.scenario.loading import load_scenario, resolve_scenario
from hqp_bench.scenario.schema import Scenario
from hqp_bench.runs.sim import BATCH_TICKS, run
from hqp_bench.signals.trace import Trace, TraceListener

LOGS = Path("logs")


@dataclass
class RunResult:
    label: str
    scenario: Scenario
    trace: Trace
    metrics: metrics_mod.RunMetrics
    path: Path | None
    wall_time: float
    abrupt: bool
    live_error: str = ""  # what went wrong with an added listener, the live stream (not the run)
    # how far the transitions' reference cascades went beyond the torque limits
    reference_use: ReferenceUse | None = None
    # the priority violation of the kept tasks (measure_priority=True), else None
    priority: PriorityViolation | None = None
    # a paced run's deadlines: the misses, their causes, the longest hold (--realtime)
    realtime: RealtimeReport | None = None

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated seconds per wall-clock second of the loop, recording
        included (from the first tick until the recording is finished; the set-up before the
        first tick, building the model and starting the recorder's process, is not)."""
        return self.trace.n_ticks * self.trace.dt / self.wall_time if self.wall_time > 0 else float("inf")


def _model_reference(path: Path) -> str:
    """``models/<file>`` for a shipped model (recordings stay portable between a checkout and
    an installed copy), else the absolute path."""
    from hqp_bench.resources import models_dir

    try:
        return "models/" + str(Path(path).resolve().relative_to(models_dir()))
    except ValueError:
        return str(Path(path).resolve())


def output_path(scenario: Scenario, abrupt: bool, out: str | Path | None, suffix: str = "") -> Path:
    """``logs/<name>[-abrupt][suffix].mcap``, or inside/at ``out``."""
    stem = scenario.name + ("-abrupt" if abrupt else "") + suffix
    if out is None:
        return LOGS / f"{stem}.mcap"
    out = Path(out)
    if out.suffix == ".mcap":
        return out
    return out / f"{stem}.mcap"


def run_scenario(scenario: str | Path | Scenario, overrides: list[str] | tuple = (),
                 abrupt: bool = False, out: str | Path | None = None, quiet: bool = True,
                 record: bool = True, label: str | None = None, suffix: str = "",
                 duration: float | None = None, argv: list[str] | None = None,
                 realtime: bool | None = None, pacing: Pacing | None = None,
                 listeners: list[TraceListener] | tuple = (),
                 recorder_process: bool = True,
                 add_listeners: Sequence[Callable[[Built, dict], TraceListener]] = (),
                 measure_priority: bool = False) -> RunResult:
    """Build and run one scenario; returns the trace, its metrics and the recording's path.

    ``realtime`` (default: the scenario's ``controller.realtime``) paces the loop at wall-clock
    2 kHz with deadlines (:mod:`hqp_bench.runs.realtime`); ``pacing`` overrides it (e.g. injected
    step times). ``listeners`` get the trace's rows as the loop runs, after the recorder.
    ``recorder_process=False`` records in this process instead (waiting for each batch).
    ``add_listeners``: factories of listeners that need the built scenario, called with it and
    the run's meta before the clock starts (the CLI's live stream,
    :func:`hqp_bench.viz.live.live_listener`); one with an ``after_run(trace) -> str`` method
    is given the trace once the run's clock has stopped and the recording is complete, and
    says what went wrong with it ("" for nothing: the run itself is not affected).
    ``measure_priority``: measure the priority violation of the kept tasks on every transition
    tick (:mod:`hqp_bench.control.priority`; after the controller's clock, not in its time)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(
        resolve_scenario(scenario), overrides)
    built = build(sc, abrupt=abrupt)
    if measure_priority:
        built.controller.priority = PriorityViolation()
    T = sc.duration if duration is None else duration
    label = label or (sc.name + ("-abrupt" if abrupt else "") + suffix)
    meta = {
        "scenario": sc.text,
        "scenario_name": sc.name,
        "label": label,
        "abrupt": abrupt,
        "overrides": list(overrides),
        "command_line": " ".join(argv if argv is not None else sys.argv),
        "obstacles": built.obstacles,
        # the viewer draws this model (a recording of a generated chain is not the Panda)
        "model_path": _model_reference(sc.model_path),
        # the drives' limits and reflexes (report: torque_rate_fraction; the viewer's limit line)
        "drives": built.plant.drives.limits.as_meta(),
        "robot": built.plant.robot.name if built.plant.robot is not None else None,
    }
    if built.soft_limits is not None:
        meta["soft_limits"] = {"q_min": built.soft_limits[0].tolist(),
                               "q_max": built.soft_limits[1].tolist()}
    # the host just before the run (~10 ms, before the recorder's process starts): its timings
    # are read against it (machine.host_state; summary_line, report, summary.md show it)
    meta["host"] = host_state()
    path = output_path(sc, abrupt, out, suffix) if record else None
    bar = None
    if not quiet:  # a bar on a terminal, else a plain line every few seconds (runs.progress)
        from hqp_bench.runs.progress import Progress

        bar = Progress(round(T, 3), label, unit="s sim", leave=True,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s{postfix}",
                       text=lambda n, total, post: f"{n:.1f}/{total:.1f} s simulated"
                       + (f", {post}" if post else ""))
    if pacing is None and (realtime if realtime is not None else sc.controller.realtime):
        pacing = WallClock(built.plant.dt)
    meta["realtime"] = pacing is not None
    run_listeners: list[TraceListener] = []
    if path is not None:
        check_output_file(path, "recording")  # a one-line OSError now, not after the run
        if recorder_process:
            run_listeners.append(ProcessListener(McapRecorder, path, meta=meta,
                                                 provenance=provenance()))
        else:
            run_listeners.append(McapRecorder(path, meta=meta))
    run_listeners.extend(listeners)
    if bar is not None:
        run_listeners.append(_ProgressBar(bar))
    # (made before the clock starts: spawning a viewer is not the run's time)
    added = [make(built, meta) for make in add_listeners]
    run_listeners.extend(added)
    live_error = ""
    trace: Trace | None = None
    try:
        trace = run(built.plant, built.controller, T, ee_task=built.ee_task,
                    listeners=run_listeners, progress_every=BATCH_TICKS, pacing=pacing)
    finally:
        for lst in added:  # after the MCAP is complete (a stream waits at most its timeout)
            after_run = getattr(lst, "after_run", None)
            if after_run is not None:
                live_error = after_run(trace) or live_error
        if bar is not None:
            bar.close()
    trace.meta.update(meta)
    wall = trace.wall_time
    m = metrics_mod.compute(trace, built.soft_limits)
    if measure_priority:
        pv = built.controller.priority  # NaN: no transition tick had a kept task to measure
        m.priority_violation = pv.max_violation if pv.ticks else float("nan")
    rt = (realtime_report(pacing, trace.deadline_missed[:trace.n_ticks], trace.dt,
                          meta.get("host")) if pacing is not None else None)
    return RunResult(label, sc, trace, m, path, wall, abrupt, live_error,
                     built.controller.reference_use, built.controller.priority, rt)


class _ProgressBar:
    """A :class:`~hqp_bench.runs.progress.Progress` as a listener of the loop: simulated
    seconds done and the RTF so far."""

    def __init__(self, bar) -> None:
        self.bar, self.t_wall = bar, time.perf_counter()

    def start(self, trace: Trace) -> None:
        self.t_wall = time.perf_counter()

    def rows(self, trace: Trace, start: int, stop: int) -> None:
        t = stop * trace.dt
        el = time.perf_counter() - self.t_wall
        self.bar.update(round(t, 3), f"RTF {t / el:.2f}" if el > 0 else "")

    def close(self, trace: Trace, interrupted: bool, error: str) -> None:
        self.rows(trace, 0, trace.n_ticks)


def drives_note(m: metrics_mod.RunMetrics) -> str:
    """The drives' part of a summary: the reflex that powered the arm off, or that none
    tripped, with the largest torque rate over its limit."""
    rate = (f"largest dτ/dt {m.torque_rate_fraction * 100:.1f} % of its limit"
            if np.isfinite(m.torque_rate_fraction) else "no torque-rate limit")
    rx = m.reflex
    if rx is None:
        return f"drives: no reflex ({rate})"
    return (f"drives: POWERED OFF at t = {m.powered_off_at:.4f} s by the {rx['kind']} reflex "
            f"of {rx['joint']} ({rx['value']:.4g} > {rx['limit']:.4g} {rx['unit']}; {rate} "
            "until then)")


def summary_line(r: RunResult) -> str:
    m = r.metrics
    parts = [
        f"{r.label}: {m.ticks} ticks ({m.duration:.2f} s)",
        f"max Δτ/tick {m.max_dtau:.4f} Nm",
        f"peak |τ| {max(m.peak_torque_per_joint, default=0.0):.1f} Nm",
        f"QP/tick {m.qp_per_tick_mean:.2f} (max {m.qp_per_tick_max})",
        f"controller {m.tick_mean_s * 1e3:.3f} ms mean / {m.tick_p99_s * 1e3:.3f} ms p99"
        + metrics_mod.host_note(m),
        f"RTF {r.rtf:.2f}",
    ]
    if r.realtime is not None:
        parts.extend(r.realtime.lines())
    elif r.trace.meta.get("realtime"):
        parts.append(f"realtime: deadline missed on {m.deadline_miss_share * 100:.2f} % of ticks "
                     f"(controller steps over 0.5 ms: {m.over_budget_share * 100:.2f} %)")
    if np.isfinite(m.min_obstacle_distance):
        parts.append(f"min obstacle distance {metrics_mod.distance_cm(m.min_obstacle_distance)}")
    if np.isfinite(m.min_manipulability):
        parts.append(f"min manipulability {m.min_manipulability:.4f}")
    if any(m.max_joint_excursion_deg):
        parts.append(f"max excursion past soft limits {max(m.max_joint_excursion_deg):.2f}°")
    ru = r.reference_use
    if ru is not None and ru.ticks_beyond:
        parts.append(f"references beyond the torque limits on {ru.ticks_beyond} of "
                     f"{ru.transition_ticks} transition ticks (at most {ru.max_excess:.2f} "
                     f"τ_max, t = {ru.t_max_excess:.3f} s)")
    if ru is not None and ru.ticks_damped:
        parts.append(f"cascades damped near a rank loss on {ru.ticks_damped} of "
                     f"{ru.damping_ticks} transition ticks (at most {ru.max_withheld:.0%} of "
                     f"a step withheld, t = {ru.t_max_withheld:.3f} s)")
    parts.append(drives_note(m))
    if m.solver_failures:
        parts.append(f"fallback ticks {m.solver_failures}")
    if m.error:
        parts.append(f"ERROR: {m.error}")
    if r.path is not None:
        parts.append(f"-> {r.path}")
    return "\n  ".join(parts)
