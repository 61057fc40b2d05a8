"""``hqp-bench bench``: controller time per tick, QPs per tick and real-time factor, per run.

Figures only, never assertions: machines are shared and noisy. Ratios are measured within one
run of the benchmark (same machine, same moment).
"""

from __future__ import annotations

import platform
import tempfile
from pathlib import Path

import numpy as np

from hqp_bench.qp_backends import backend_names
from hqp_bench.runner import run_scenario

SCENARIOS = ["joint_limit", "singularity", "obstacle", "swap3"]


def machine_facts() -> dict:
    import mujoco
    import proxsuite

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "mujoco": mujoco.__version__,
            "proxsuite": getattr(proxsuite, "__version__", "?"), "platform": platform.platform()}


def bench(scenarios: list[str] | None = None, backends: tuple[str, ...] = ("proxsuite",),
          duration: float | None = None, quiet: bool = True) -> dict:
    """Run every scenario with and without transitions (per backend); returns the figures."""
    runs: dict[str, dict] = {}
    traces = {}
    # the foundation's 2-task reach (EE ≺ posture), no recording
    from hqp_bench.demo import reach_demo
    from hqp_bench.metrics import compute

    for backend in backends:
        import time as _time

        w0 = _time.perf_counter()
        tr = reach_demo(backend=backend)
        wall = _time.perf_counter() - w0
        m = compute(tr)
        key = "reach" + ("" if backend == backends[0] else f"@{backend}")
        runs[key] = {"ticks": m.ticks, "tick_mean_s": m.tick_mean_s, "tick_p50_s": m.tick_p50_s,
                     "tick_p99_s": m.tick_p99_s, "tick_max_s": m.tick_max_s,
                     "qp_per_tick_mean": m.qp_per_tick_mean, "qp_per_tick_max": m.qp_per_tick_max,
                     "over_budget_share": m.over_budget_share,
                     "rtf": m.ticks * tr.dt / wall, "backend": backend}
        traces[key] = tr
    with tempfile.TemporaryDirectory() as tmp:
        for name in scenarios or SCENARIOS:
            for backend in backends:
                for abrupt in (False, True):
                    key = name + ("-abrupt" if abrupt else "") + (
                        "" if backend == backends[0] else f"@{backend}")
                    r = run_scenario(name, overrides=[f"controller.backend={backend}"],
                                     abrupt=abrupt, out=Path(tmp), quiet=quiet,
                                     duration=duration, label=key)
                    m = r.metrics
                    runs[key] = {"ticks": m.ticks, "tick_mean_s": m.tick_mean_s,
                                 "tick_p50_s": m.tick_p50_s, "tick_p99_s": m.tick_p99_s,
                                 "tick_max_s": m.tick_max_s, "qp_per_tick_mean": m.qp_per_tick_mean,
                                 "qp_per_tick_max": m.qp_per_tick_max,
                                 "over_budget_share": m.over_budget_share, "rtf": r.rtf,
                                 "backend": backend}
                    traces[key] = r.trace
    # the same runs with another backend: the largest torque difference (regression tolerance)
    for key, tr in traces.items():
        if "@" in key:
            base = traces[key.split("@")[0]]
            n = min(base.n_ticks, tr.n_ticks)
            runs[key]["max_tau_diff_vs_default"] = float(np.abs(base.tau[:n] - tr.tau[:n]).max())
    return {"runs": runs, "machine": machine_facts()}


def table(result: dict) -> str:
    head = ("run", "ticks", "mean ms", "p50 ms", "p99 ms", "max ms", "QP/tick", "QP max",
            ">0.5 ms", "RTF", "Δτ vs default")
    lines = [" | ".join(head), "-" * 100]
    for key, r in result["runs"].items():
        lines.append(" | ".join([
            key, str(r["ticks"]), f"{r['tick_mean_s'] * 1e3:.3f}", f"{r['tick_p50_s'] * 1e3:.3f}",
            f"{r['tick_p99_s'] * 1e3:.3f}", f"{r['tick_max_s'] * 1e3:.3f}",
            f"{r['qp_per_tick_mean']:.2f}", str(r["qp_per_tick_max"]),
            f"{r['over_budget_share'] * 100:.1f} %", f"{r['rtf']:.2f}",
            f"{r['max_tau_diff_vs_default']:.2e}" if "max_tau_diff_vs_default" in r else ""]))
    runs = result["runs"]
    if "swap3" in runs and "swap3-abrupt" in runs:
        ratio = runs["swap3"]["tick_mean_s"] / runs["swap3-abrupt"]["tick_mean_s"]
        lines.append(f"swap3 continuous/abrupt mean tick time: {ratio:.2f} (paper: 0.37/0.23 = 1.61)")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, numpy "
                 f"{m['numpy']}, mujoco {m['mujoco']}, proxsuite {m['proxsuite']}")
    return "\n".join(lines)


def bench_main(args) -> int:
    result = bench(args.scenario or None, tuple(args.backend or backend_names()),
                   args.duration, quiet=args.quiet)
    print(table(result))
    if args.json:
        from hqp_bench.jsonout import dumps

        Path(args.json).write_text(dumps(result, indent=2))
    return 0
