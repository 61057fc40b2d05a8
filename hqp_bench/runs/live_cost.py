"""What streaming a run to Rerun costs the controller: runs with and without the live stream
(``run --rrd``), interleaved in one process (``python -m hqp_bench.runs.live_cost [SCENARIO
[DURATION [REPEATS]]]``; docs/recording.md). Figures only, never assertions."""

from __future__ import annotations

import sys
from pathlib import Path

from hqp_bench.runs.runner import run_scenario
from hqp_bench.viz.live import live_listener

__all__ = ["bench"]


def bench(scenario: str = "swap3", duration: float = 5.0, repeats: int = 3) -> dict[str, float]:
    """Controller time with and without streaming to an ``.rrd`` file, runs interleaved
    (off, rrd, off, rrd, ...) in one process so both see the same machine; prints each run
    and the medians, returns the medians and their ratios. The MCAP is written in both."""
    import statistics
    import tempfile

    import numpy as np

    figures: dict[str, list[tuple[float, float, float]]] = {"off": [], "rrd": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for mode in ("off", "rrd"):
                stream = {"rrd": Path(tmp) / f"{r}.rrd"} if mode == "rrd" else None
                res = run_scenario(scenario, duration=duration, out=Path(tmp) / f"{mode}{r}.mcap",
                                   add_listeners=[live_listener(**stream)] if stream else ())
                st = res.trace.solve_time * 1e3
                row = (float(np.mean(st)), float(np.percentile(st, 99)), res.rtf)
                figures[mode].append(row)
                print(f"{scenario} {duration:g} s  stream {mode:3s}  controller "
                      f"{row[0]:.3f} ms mean / {row[1]:.3f} ms p99  RTF {row[2]:.2f}"
                      + (f"  ({res.live_error})" if res.live_error else ""))
    med = {f"{k}_{mode}": statistics.median(v[i] for v in figures[mode])
           for mode in figures for i, k in enumerate(("mean_ms", "p99_ms", "rtf"))}
    med["p99_ratio"] = med["p99_ms_rrd"] / med["p99_ms_off"]
    med["mean_ratio"] = med["mean_ms_rrd"] / med["mean_ms_off"]
    print(f"medians of {repeats}: p99 {med['p99_ms_off']:.3f} ms without, "
          f"{med['p99_ms_rrd']:.3f} ms with the stream (ratio {med['p99_ratio']:.3f}); "
          f"mean ratio {med['mean_ratio']:.3f}")
    return med


if __name__ == "__main__":  # python -m hqp_bench.runs.live_cost [SCENARIO [DURATION [REPEATS]]]
    args = sys.argv[1:]
    bench(args[0] if args else "swap3", float(args[1]) if len(args) > 1 else 5.0,
          int(args[2]) if len(args) > 2 else 3)
