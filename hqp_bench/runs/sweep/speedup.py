"""The process engine's speed-up: one 8-variant campaign with ``--workers 1`` and then with
``--workers 2``, side by side, each into a fresh directory (nothing is resumed).

    python -m hqp_bench.runs.sweep.speedup [--duration S] [--engine processes|ray]

prints both wall-clock times, their ratio, the cores the workers actually got (their CPU time
over the wall time) and the load average around them (the figures in ``docs/campaigns.md``
come from here). It asserts nothing: a shared machine's load moves it.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from hqp_bench.scenario.loading import resolve_scenario
from hqp_bench.runs.sweep.main import run_campaign
from hqp_bench.runs.sweep.spec import Campaign, expand, grid_axis, validate


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def measure(workers: int, duration: float, engine: str, out: Path) -> tuple[float, float]:
    """Wall-clock seconds of the campaign, and the cores its workers used on average (their CPU
    seconds / wall seconds: below the worker count when the machine did not give the cores)."""
    camp = Campaign(scenario=resolve_scenario("joint_limit"), sets=[f"duration={duration}"],
                    grid=[grid_axis("tasks.ee.kp=100,150,200,250,300,350,400,450")],
                    workers=workers, engine=engine, record="none")
    variants = expand(camp)
    validate(camp, variants)
    t0, c0 = time.perf_counter(), _children_cpu()
    code = run_campaign(camp, variants, out, quiet=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if code != 0:
        raise SystemExit(f"the campaign failed (exit {code}); see {out / 'summary.md'}")
    return wall, cpu / wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3.0, help="simulated seconds per variant")
    p.add_argument("--engine", default="processes", choices=["processes", "ray"])
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hqp-speedup-") as tmp:
        load0 = os.getloadavg()
        t1, u1 = measure(1, args.duration, args.engine, Path(tmp) / "w1")
        t2, u2 = measure(2, args.duration, args.engine, Path(tmp) / "w2")
        load1 = os.getloadavg()
    print(f"8 variants of joint_limit ({args.duration:g} s simulated each), engine {args.engine}, "
          f"{os.cpu_count()} cores")
    print(f"--workers 1: {t1:.1f} s   --workers 2: {t2:.1f} s   speed-up {t1 / t2:.2f}x")
    if args.engine == "processes":
        print(f"cores the workers used on average: {u1:.2f} with 1 worker, {u2:.2f} with 2")
    print(f"load average (1 min) before {load0[0]:.2f}, after {load1[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
