"""Run scenarios headlessly: build, simulate, record to MCAP, summarise.

``run_scenario`` is what ``hqp-bench run`` and ``make run`` call. The recording is written in
batches while the loop runs (a background writer thread, never inside the control step) and is
always finished — also on Ctrl-C, SIGTERM or an exception — so the file is readable up to the
last batch.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hqp_bench import metrics as metrics_mod
from hqp_bench.build import build
from hqp_bench.record import McapRecorder
from hqp_bench.scenario import Scenario, load_scenario, resolve_scenario
from hqp_bench.sim import run
from hqp_bench.trace import Trace

LOGS = Path("logs")
BATCH_TICKS = 2000  # one recorder batch per simulated second


@dataclass
class RunResult:
    label: str
    scenario: Scenario
    trace: Trace
    metrics: metrics_mod.RunMetrics
    path: Path | None
    wall_time: float
    abrupt: bool

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated seconds per wall-clock second (recording included)."""
        return self.trace.n_ticks * self.trace.dt / self.wall_time if self.wall_time > 0 else float("inf")


def _repo_relative(path: Path) -> str:
    """``path`` relative to the repository when it is inside it (recordings stay portable)."""
    root = Path(__file__).resolve().parents[1]
    try:
        return str(Path(path).resolve().relative_to(root))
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
                 duration: float | None = None, argv: list[str] | None = None) -> RunResult:
    """Build and run one scenario; returns the trace, its metrics and the recording's path."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(
        resolve_scenario(scenario), overrides)
    built = build(sc, abrupt=abrupt)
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
        "model_path": _repo_relative(sc.model_path),
    }
    if built.soft_limits is not None:
        meta["soft_limits"] = {"q_min": built.soft_limits[0].tolist(),
                               "q_max": built.soft_limits[1].tolist()}
    path = output_path(sc, abrupt, out, suffix) if record else None
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=round(T, 3), unit="s sim", desc=label, leave=True,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s {postfix}")
    t_wall = time.perf_counter()
    recorder = None
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        recorder = McapRecorder(path, meta=meta, background=True)

    def on_tick(i: int, t: float, trace: Trace) -> None:
        if recorder is not None and i > 0:
            recorder.write_ticks(trace, stop=i, events=list(built.controller.events))
        if bar is not None:
            el = time.perf_counter() - t_wall
            bar.n = round(t, 3)
            bar.set_postfix_str(f"RTF {t / el:.2f}" if el > 0 else "")
            bar.refresh()

    trace: Trace | None = None
    try:
        trace = run(built.plant, built.controller, T, ee_task=built.ee_task,
                    on_tick=on_tick, progress_every=BATCH_TICKS)
        trace.meta.update(meta)
    finally:
        if recorder is not None:
            if trace is None:  # the loop itself raised (it normally keeps its errors)
                recorder.finish(None, interrupted=True, error="run ended by an exception")
            else:
                recorder.write_ticks(trace, events=list(trace.events))
                recorder.finish(trace, interrupted=trace.interrupted, error=trace.error)
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t_wall
    m = metrics_mod.compute(trace, built.soft_limits)
    return RunResult(label, sc, trace, m, path, wall, abrupt)


def summary_line(r: RunResult) -> str:
    m = r.metrics
    parts = [
        f"{r.label}: {m.ticks} ticks ({m.duration:.2f} s)",
        f"max Δτ/tick {m.max_dtau:.4f} Nm",
        f"peak |τ| {max(m.peak_torque_per_joint):.1f} Nm",
        f"QP/tick {m.qp_per_tick_mean:.2f} (max {m.qp_per_tick_max})",
        f"controller {m.tick_mean_s * 1e3:.3f} ms mean / {m.tick_p99_s * 1e3:.3f} ms p99",
        f"RTF {r.rtf:.2f}",
    ]
    if np.isfinite(m.min_obstacle_distance):
        parts.append(f"min obstacle distance {m.min_obstacle_distance * 100:.1f} cm")
    if np.isfinite(m.min_manipulability):
        parts.append(f"min manipulability {m.min_manipulability:.4f}")
    if any(m.max_joint_excursion_deg):
        parts.append(f"max excursion past soft limits {max(m.max_joint_excursion_deg):.2f}°")
    if m.solver_failures:
        parts.append(f"fallback ticks {m.solver_failures}")
    if m.error:
        parts.append(f"ERROR: {m.error}")
    if r.path is not None:
        parts.append(f"-> {r.path}")
    return "\n  ".join(parts)
