"""``hqp-bench bench``: controller time per tick, QPs per tick and real-time factor, per run.

Figures only, never assertions: machines are shared and noisy. Ratios are measured within one
run of the benchmark (same machine, same moment).
"""

from __future__ import annotations

import json
import sys
import platform
import tempfile
from pathlib import Path

import numpy as np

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


def _variants(backends: tuple[str, ...], cores: tuple[str, ...]) -> list[tuple[str, str, str]]:
    """(backend, core, key suffix) of every variant; the first has no suffix, the others name
    what differs from it (``@quadprog``, ``@reference``, ``@quadprog+reference``)."""
    out = []
    for backend in backends:
        for core in cores:
            diff = [v for v, first in ((backend, backends[0]), (core, cores[0])) if v != first]
            out.append((backend, core, "@" + "+".join(diff) if diff else ""))
    return out


def bench(scenarios: list[str] | None = None, backends: tuple[str, ...] = ("proxsuite",),
          duration: float | None = None, quiet: bool = True,
          cores: tuple[str, ...] = ("compiled",)) -> dict:
    """Run every scenario with and without transitions (per backend and HQP core); returns the
    figures, with ``compile_s``: the seconds the compiled core took to build or load."""
    runs: dict[str, dict] = {}
    traces = {}
    # the foundation's 2-task reach (EE ≺ posture), no recording
    from hqp_bench.demo import reach_demo
    from hqp_bench.metrics import compute
    from hqp_bench import core as _core

    compile_s = None
    if "compiled" in cores:
        _core.load()
        compile_s = _core.compile_s
    variants = _variants(backends, cores)
    for backend, core, suffix in variants:
        import time as _time

        w0 = _time.perf_counter()
        tr = reach_demo(backend=backend, core=core)
        wall = _time.perf_counter() - w0
        m = compute(tr)
        key = "reach" + suffix
        runs[key] = {"ticks": m.ticks, "tick_mean_s": m.tick_mean_s, "tick_p50_s": m.tick_p50_s,
                     "tick_p99_s": m.tick_p99_s, "tick_max_s": m.tick_max_s,
                     "qp_per_tick_mean": m.qp_per_tick_mean, "qp_per_tick_max": m.qp_per_tick_max,
                     "over_budget_share": m.over_budget_share,
                     "rtf": m.ticks * tr.dt / wall, "backend": backend, "core": core}
        traces[key] = tr
    with tempfile.TemporaryDirectory() as tmp:
        for name in scenarios or SCENARIOS:
            for backend, core, suffix in variants:
                for abrupt in (False, True):
                    key = name + ("-abrupt" if abrupt else "") + suffix
                    r = run_scenario(name, overrides=[f"controller.backend={backend}",
                                                      f"controller.core={core}"],
                                     abrupt=abrupt, out=Path(tmp), quiet=quiet,
                                     duration=duration, label=key)
                    m = r.metrics
                    runs[key] = {"ticks": m.ticks, "tick_mean_s": m.tick_mean_s,
                                 "tick_p50_s": m.tick_p50_s, "tick_p99_s": m.tick_p99_s,
                                 "tick_max_s": m.tick_max_s, "qp_per_tick_mean": m.qp_per_tick_mean,
                                 "qp_per_tick_max": m.qp_per_tick_max,
                                 "over_budget_share": m.over_budget_share, "rtf": r.rtf,
                                 "backend": backend, "core": core}
                    traces[key] = r.trace
    # the same runs with another backend: the largest torque difference (regression tolerance)
    for key, tr in traces.items():
        if "@" in key:
            base = traces[key.split("@")[0]]
            n = min(base.n_ticks, tr.n_ticks)
            runs[key]["max_tau_diff_vs_default"] = float(np.abs(base.tau[:n] - tr.tau[:n]).max())
    return {"runs": runs, "compile_s": compile_s, "compiled_now": _core.compiled_now,
            "machine": machine_facts()}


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
    if result.get("compile_s") is not None:
        how = "compiled" if result.get("compiled_now") else "loaded from numba's cache"
        lines.append(f"compiled HQP core: {how} in {result['compile_s']:.2f} s")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, numpy "
                 f"{m['numpy']}, mujoco {m['mujoco']}, proxsuite {m['proxsuite']}")
    return "\n".join(lines)


def bench_main(args) -> int:
    from hqp_bench.core import CoreUnavailable

    try:
        result = bench(args.scenario or None, tuple(args.backend or ["proxsuite", "quadprog"]),
                       args.duration, quiet=args.quiet, cores=tuple(args.core or ["compiled"]))
    except CoreUnavailable as exc:
        print(f"hqp-bench bench: {exc}", file=sys.stderr)
        return 2
    print(table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0
