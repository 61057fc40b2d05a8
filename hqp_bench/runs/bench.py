"""``hqp-bench bench``: controller time per tick, QPs per tick and real-time factor, per run.

Figures only, never assertions: machines are shared and noisy. Ratios are measured within one
run of the benchmark (same machine, same moment).
"""

from __future__ import annotations

import math
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hqp_bench.machine import host_probe_us
from hqp_bench.qp.backends import backend_names
from hqp_bench.runs.runner import run_scenario
from hqp_bench.runs.tick_parts import parts_line, tick_parts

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


def _loop_p50(trace) -> float | None:
    """The median wall time of the run loop's ticks (the ``loop_time`` signal), None if none."""
    lt = trace.loop_time[:trace.n_ticks]
    lt = lt[np.isfinite(lt)]
    return float(np.median(lt)) if lt.size else None


def _run_figures(m, rtf: float, backend: str, core: str, probe: list[float], trace) -> dict:
    """One run's entry of ``bench()["runs"]``, from its metrics (``runs.metrics.compute``)
    and its trace (the loop's tick: ``loop_tick_p50_s``)."""
    return {"ticks": m.ticks, "tick_mean_s": m.tick_mean_s, "tick_p50_s": m.tick_p50_s,
            "loop_tick_p50_s": _loop_p50(trace),
            "tick_p99_s": m.tick_p99_s, "tick_max_s": m.tick_max_s,
            "qp_per_tick_mean": m.qp_per_tick_mean, "qp_per_tick_max": m.qp_per_tick_max,
            "over_budget_share": m.over_budget_share, "rtf": rtf, "backend": backend,
            "core": core, "host_probe_us": probe}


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
    from hqp_bench.runs.demo import reach_demo
    from hqp_bench.runs.metrics import compute
    from hqp_bench.kernels import build as _core

    compile_s = None
    if "compiled" in cores:
        _core.load()
        compile_s = _core.compile_s
    variants = _variants(backends, cores)
    # the C floor of a tick, sampled between the runs (compiled core only): the least sample
    # is the one the host slowed least, so the loop's ratio to it is never read too low
    floor_samples: list[dict] = []
    sample_floor = _floor_sampler(cores, floor_samples)
    # the host probe between two runs: the one after a run is the one before the next
    probe = host_probe_us()
    for backend, core, suffix in variants:
        w0 = time.perf_counter()
        tr = reach_demo(backend=backend, core=core)
        wall = time.perf_counter() - w0
        m = compute(tr)
        key = "reach" + suffix
        after = host_probe_us()
        runs[key] = _run_figures(m, m.ticks * tr.dt / wall, backend, core, [probe, after], tr)
        probe = after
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
                    after = host_probe_us()
                    sample_floor()
                    runs[key] = _run_figures(r.metrics, r.rtf, backend, core, [probe, after],
                                             r.trace)
                    probe = after
                    traces[key] = r.trace
    runs_names = scenarios or SCENARIOS
    rec_scenario = "swap3" if "swap3" in runs_names else runs_names[0]
    recording = recording_cost(rec_scenario, backends[0], duration if duration else 8.0,
                               quiet=quiet, core=cores[0])
    rt_scenario = "obstacle" if "obstacle" in runs_names else runs_names[0]
    realtime = realtime_run(rt_scenario, backends[0], duration, quiet=quiet, core=cores[0])
    # the same runs with another backend: the largest torque difference (regression tolerance)
    for key, tr in traces.items():
        if "@" in key:
            base = traces[key.split("@")[0]]
            n = min(base.n_ticks, tr.n_ticks)
            runs[key]["max_tau_diff_vs_default"] = float(np.abs(base.tau[:n] - tr.tau[:n]).max())
    floor = _floor_figures(runs, floor_samples)
    # where swap3's loop tick goes (the plant's calls, the controller, the rest; no recording)
    parts = (tick_parts("swap3", duration if duration else 8.0,
                        (f"controller.backend={backends[0]}", f"controller.core={cores[0]}"))
             if "swap3" in runs_names else None)
    return {"runs": runs, "recording": recording, "realtime": realtime, "floor": floor,
            "loop_parts": parts,
            "compile_s": compile_s, "compiled_now": _core.compiled_now,
            "machine": machine_facts()}


def _floor_sampler(cores: tuple[str, ...], samples: list[dict]):
    """A function that appends one :func:`hqp_bench.runs.floor.floor_tick_s` (3 blocks, about
    20 ms) to ``samples`` each time it is called; it does nothing without the compiled core
    (the floor is its kernel)."""
    if "compiled" not in cores:
        return lambda: None
    from hqp_bench.runs.floor import floor_tick_s

    return lambda: samples.append(floor_tick_s(blocks=FLOOR_SAMPLE_BLOCKS))


#: blocks of each floor sample taken between the bench's runs (runs.floor: 400 ticks a block)
FLOOR_SAMPLE_BLOCKS = 3


def _floor_figures(runs: dict, samples: list[dict]) -> dict | None:
    """The C floor of a Panda tick (:func:`hqp_bench.runs.floor.floor_tick_s`) beside swap3's
    loop tick (recording on) of this bench: ``floor_tick_s`` the least of the samples taken
    between the runs (``floor_samples_s``: each sample's median block; a loaded host only
    slows a sample, so the least is the floor's best estimate, and the loop's ratio to it is
    never read too low), ``mj_step_python_s`` that sample's, ``loop_tick_p50_s``,
    ``loop_vs_floor``. None without samples (no compiled core)."""
    if not samples:
        return None
    best = min(samples, key=lambda f: f["floor_tick_s"])
    floor = dict(best)
    floor["floor_samples_s"] = [f["floor_tick_s"] for f in samples]
    swap3 = runs.get("swap3")
    loop = swap3.get("loop_tick_p50_s") if swap3 else None
    floor["loop_tick_p50_s"] = loop
    floor["loop_vs_floor"] = loop / floor["floor_tick_s"] if loop else None
    return floor


def recording_cost(scenario: str = "swap3", backend: str = "proxsuite",
                   duration: float | None = None, pairs: int = 2, quiet: bool = True,
                   core: str = "compiled") -> dict:
    """Controller step times of one scenario with the MCAP recording on and off, in ``pairs``
    alternating off/on runs (``bench`` uses 8 s of swap3 unless ``--duration`` is given), so
    that a change in the machine's load hits both alike; the ticks of each mode pooled.
    ``p99_gap``: p99 on / p99 off - 1 (issue 14's target: <= 0.10). ``p99_noise``: how far
    apart the p99s of two runs of one mode are (largest / smallest - 1, over both modes;
    each run's in ``run_p99_s``), the measure's own scatter: a gap within it is not the
    recorder's. ``run_host_probe_us``: :func:`host_probe_us` before each run."""
    import os

    load_before = os.getloadavg()
    times: dict[str, list[np.ndarray]] = {"record_off": [], "record_on": []}
    rtf: dict[str, list[float]] = {"record_off": [], "record_on": []}
    probes: dict[str, list[float]] = {"record_off": [], "record_on": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(pairs):
            for mode in ("record_off", "record_on"):
                probes[mode].append(host_probe_us())
                r = run_scenario(scenario, overrides=[f"controller.backend={backend}",
                                                      f"controller.core={core}"],
                                 out=Path(tmp), record=mode == "record_on", quiet=quiet,
                                 duration=duration, label=f"{scenario}-{mode}-{k}")
                st = r.trace.solve_time[:r.trace.n_ticks]
                times[mode].append(st[np.isfinite(st)])
                rtf[mode].append(r.rtf)
    out: dict = {"scenario": scenario, "pairs": pairs,
                 "loadavg_1min": [load_before[0], os.getloadavg()[0]]}
    noise = 0.0
    for mode, parts in times.items():
        st = np.concatenate(parts)  # percentiles as metrics.compute takes them
        run_p99 = [float(np.percentile(part, 99)) if len(part) else math.nan for part in parts]
        out[mode] = {"ticks": int(len(st)), "tick_mean_s": float(st.mean()),
                     "tick_p99_s": float(np.percentile(st, 99)), "tick_max_s": float(st.max()),
                     "rtf": float(np.mean(rtf[mode])), "run_p99_s": run_p99,
                     "run_host_probe_us": probes[mode]}
        seen = [p for p in run_p99 if math.isfinite(p)]  # (a run without a step has none)
        if seen:
            noise = max(noise, max(seen) / min(seen) - 1.0)
    out["p99_gap"] = out["record_on"]["tick_p99_s"] / out["record_off"]["tick_p99_s"] - 1.0
    out["p99_noise"] = noise if pairs > 1 else math.nan  # (one run a mode: no scatter to see)
    out["mean_gap"] = out["record_on"]["tick_mean_s"] / out["record_off"]["tick_mean_s"] - 1.0
    return out


def realtime_run(scenario: str = "obstacle", backend: str = "proxsuite",
                 duration: float | None = None, quiet: bool = True,
                 core: str = "compiled") -> dict:
    """One run paced at wall-clock 2 kHz (``hqp-bench run SCENARIO --realtime``), recording
    on: the share of ticks on which the drives held the previous torque, the share of
    controller steps over 0.5 ms, and how late the controller woke up after its releases."""
    import os

    from hqp_bench.runs.realtime import WallClock

    pacing = WallClock(0.5e-3)
    with tempfile.TemporaryDirectory() as tmp:
        r = run_scenario(scenario, overrides=[f"controller.backend={backend}",
                                              f"controller.core={core}"], out=Path(tmp),
                         quiet=quiet, duration=duration, pacing=pacing,
                         label=f"{scenario}-realtime")
    late = np.asarray(pacing.woke_late) if pacing.woke_late else np.zeros(1)
    m = r.metrics
    return {"scenario": scenario, "ticks": m.ticks, "deadline_miss_share": m.deadline_miss_share,
            "over_budget_share": m.over_budget_share, "tick_mean_s": m.tick_mean_s,
            "tick_p99_s": m.tick_p99_s, "steps": int(np.isfinite(r.trace.solve_time).sum()),
            "wake_late_p50_s": float(np.percentile(late, 50)),
            "wake_late_p99_s": float(np.percentile(late, 99)),
            "wake_late_max_s": float(late.max()), "loadavg_1min": os.getloadavg()[0]}


def table(result: dict) -> str:
    head = ("run", "ticks", "mean ms", "p50 ms", "p99 ms", "max ms", "QP/tick", "QP max",
            ">0.5 ms", "RTF", "host µs", "Δτ vs default")
    lines = [" | ".join(head), "-" * 100]
    for key, r in result["runs"].items():
        lines.append(" | ".join([
            key, str(r["ticks"]), f"{r['tick_mean_s'] * 1e3:.3f}", f"{r['tick_p50_s'] * 1e3:.3f}",
            f"{r['tick_p99_s'] * 1e3:.3f}", f"{r['tick_max_s'] * 1e3:.3f}",
            f"{r['qp_per_tick_mean']:.2f}", str(r["qp_per_tick_max"]),
            f"{r['over_budget_share'] * 100:.1f} %", f"{r['rtf']:.2f}",
            "/".join(f"{x:.1f}" for x in r["host_probe_us"]) if "host_probe_us" in r else "",
            f"{r['max_tau_diff_vs_default']:.2e}" if "max_tau_diff_vs_default" in r else ""]))
    runs = result["runs"]
    if "swap3" in runs and "swap3-abrupt" in runs:
        ratio = runs["swap3"]["tick_mean_s"] / runs["swap3-abrupt"]["tick_mean_s"]
        lines.append(f"swap3 continuous/abrupt mean tick time: {ratio:.2f} (paper: 0.37/0.23 = 1.61)")
    rec = result.get("recording")
    if rec:
        on, off = rec["record_on"], rec["record_off"]
        spread = rec.get("p99_noise")
        noise = (f"; two runs of one mode: up to {spread * 100:.1f} % apart"
                 if spread is not None and math.isfinite(spread) else "")
        lines.append(f"recording cost ({rec['scenario']}, {rec['pairs']} alternating pairs): "
                     f"p99 {off['tick_p99_s'] * 1e3:.3f} ms off / {on['tick_p99_s'] * 1e3:.3f} ms "
                     f"on ({rec['p99_gap'] * 100:+.1f} %{noise}), mean "
                     f"{off['tick_mean_s'] * 1e3:.3f} / "
                     f"{on['tick_mean_s'] * 1e3:.3f} ms ({rec['mean_gap'] * 100:+.1f} %), RTF "
                     f"{off['rtf']:.2f} / {on['rtf']:.2f}")
    rt = result.get("realtime")
    if rt:
        lines.append(f"realtime {rt['scenario']} (paced at 2 kHz): deadline missed on "
                     f"{rt['deadline_miss_share'] * 100:.2f} % of ticks; controller steps over "
                     f"0.5 ms {rt['over_budget_share'] * 100:.1f} %; woke up late p99 "
                     f"{rt['wake_late_p99_s'] * 1e3:.3f} ms (load {rt['loadavg_1min']:.1f})")
    fl = result.get("floor")
    if fl:
        loop = fl.get("loop_tick_p50_s")
        spread = fl.get("floor_samples_s") or [fl["floor_tick_s"]]
        lines.append(f"C floor of a Panda tick (mj_step, the model quantities, a Cholesky and a "
                     f"6x7 least squares in one compiled loop): {fl['floor_tick_s'] * 1e6:.1f} µs"
                     f" (the least of {len(spread)} samples between the runs, "
                     f"{min(spread) * 1e6:.1f}-{max(spread) * 1e6:.1f})"
                     + (f"; swap3's loop tick p50 {loop * 1e6:.1f} µs = "
                        f"{fl['loop_vs_floor']:.1f}x the floor" if loop else "")
                     + f" (mj_step from Python {fl['mj_step_python_s'] * 1e6:.1f} µs)")
    if result.get("loop_parts"):
        lines.append(parts_line(result["loop_parts"]))
    if result.get("compile_s") is not None:
        how = "compiled" if result.get("compiled_now") else "loaded from numba's cache"
        lines.append(f"compiled HQP core: {how} in {result['compile_s']:.2f} s")
    probes = [x for r in runs.values() for x in r.get("host_probe_us", ())]
    if probes:
        lines.append(f"host probe (µs a Panda mj_step, before/after each run): {min(probes):.1f}-"
                     f"{max(probes):.1f}; a run's figures slow down with it (a shared host's "
                     "speed changes by the second)")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, numpy "
                 f"{m['numpy']}, mujoco {m['mujoco']}, proxsuite {m['proxsuite']}")
    return "\n".join(lines)


def bench_main(args) -> int:
    from hqp_bench.kernels.build import CoreUnavailable

    try:
        result = bench(args.scenario or None, tuple(args.backend or backend_names()),
                       args.duration, quiet=args.quiet, cores=tuple(args.core or ["compiled"]))
    except CoreUnavailable as exc:
        print(f"hqp-bench bench: {exc}", file=sys.stderr)
        return 2
    print(table(result))
    if args.json:
        from hqp_bench.io.jsonout import dumps

        Path(args.json).write_text(dumps(result, indent=2))
    return 0
