"""The ``hqp-bench`` command line.

Exit codes: 0 ok, 1 a run (or comparison) failed, 2 bad input (scenario, file, option),
130 interrupted (Ctrl-C / SIGTERM).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _sigterm_as_interrupt() -> None:
    """SIGTERM ends a run like Ctrl-C: the recording is finished, the exit code is 130."""
    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _cmd_demo(args: argparse.Namespace) -> int:
    from hqp_bench.runs.demo import reach_demo, summarise

    trace = reach_demo(backend=args.backend)
    print("2-task reach: EE +10 cm in x (T1) ≺ posture (T2), 2 s at 2 kHz")
    print(summarise(trace))
    return EXIT_OK if not trace.error else EXIT_FAILED


def _cmd_run(args: argparse.Namespace) -> int:
    from hqp_bench.qp.core import CoreUnavailable
    from hqp_bench.runs.listeners import ListenerStartError
    from hqp_bench.runs.runner import run_scenario, summary_line
    from hqp_bench.scenario.errors import ScenarioError

    _sigterm_as_interrupt()
    if args.out and len(args.scenarios) > 1 and str(args.out).endswith(".mcap"):
        print("hqp-bench run: --out must be a directory when several scenarios are given",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    live = _live_options(args)
    if live is None:
        return EXIT_BAD_INPUT
    code = EXIT_OK
    for name in args.scenarios:
        try:
            res = run_scenario(name, overrides=args.set or [], abrupt=args.abrupt, out=args.out,
                               quiet=args.quiet, argv=sys.argv,
                               realtime=True if args.realtime else None, live=live or None)
        except ScenarioError as exc:
            print(f"hqp-bench run: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except (OSError, ListenerStartError, CoreUnavailable) as exc:
            # a missing file, an output path that cannot be written, no compiled core
            print(f"hqp-bench run: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("hqp-bench run: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        print(summary_line(res))
        if res.live_error:
            print(f"hqp-bench run: warning: {res.label}: {res.live_error} (the run and its "
                  f"recording are complete)", file=sys.stderr)
        if res.trace.interrupted:
            print(f"hqp-bench run: interrupted; recording kept: {res.path}", file=sys.stderr)
            return EXIT_INTERRUPTED
        if res.trace.error:
            print(f"hqp-bench run: {res.label} failed: {res.trace.error}; recording kept: "
                  f"{res.path}", file=sys.stderr)
            code = EXIT_FAILED
    return code


def _live_options(args: argparse.Namespace) -> dict | None:
    """LiveStream keyword arguments of ``run --view/--connect/--rrd`` ({} for none); None
    after printing a one-line error for a bad value."""
    from hqp_bench.viz.live import grpc_url

    live: dict = {}
    if args.view:
        live["spawn"] = True
    if args.connect:
        try:
            live["connect"] = grpc_url(args.connect)
        except ValueError as exc:
            print(f"hqp-bench run: {exc}", file=sys.stderr)
            return None
    if args.rrd:
        if Path(args.rrd).suffix != ".rrd":
            print(f"hqp-bench run: --rrd {args.rrd}: the output must end in .rrd",
                  file=sys.stderr)
            return None
        if len(args.scenarios) > 1:
            print("hqp-bench run: --rrd takes one scenario (one .rrd per run)", file=sys.stderr)
            return None
        live["rrd"] = args.rrd
    return live


def _cmd_validate(args: argparse.Namespace) -> int:
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    code = EXIT_OK
    for name in args.scenarios:
        try:
            sc = load_scenario(resolve_scenario(name), args.set or [])
            print(f"{sc.source}: ok ({sc.name}, {sc.duration:g} s, {len(sc.tasks)} tasks, "
                  f"{len(sc.events)} events)")
        except (ScenarioError, FileNotFoundError) as exc:
            print(str(exc), file=sys.stderr)
            code = EXIT_BAD_INPUT
    return code


def _cmd_list(args: argparse.Namespace) -> int:
    from hqp_bench.scenario.loading import list_scenarios

    for name, desc in list_scenarios():
        print(f"{name:14s} {' '.join(str(desc).split())}")
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from hqp_bench.runs import metrics
    from hqp_bench.io.record import load
    from hqp_bench.runs.report import metrics_table

    rows = {}
    for p in args.runs:
        try:
            tr = load(p)
        except (FileNotFoundError, ValueError) as exc:
            print(f"hqp-bench report: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        rows[Path(p).stem] = metrics.compute(tr)
    if args.json:
        from hqp_bench.io.jsonout import dumps

        print(dumps({k: v.as_dict() for k, v in rows.items()}, indent=2))
    else:
        print(metrics_table(rows))
    return EXIT_OK


def _cmd_view(args: argparse.Namespace) -> int:
    from hqp_bench.viz.view import view_main

    return view_main(args.runs, args.save)


def _cmd_experiments(args: argparse.Namespace) -> int:
    from hqp_bench.runs.report import run_experiments

    _sigterm_as_interrupt()
    try:
        return run_experiments(out=Path(args.out), quiet=args.quiet)
    except KeyboardInterrupt:
        print("hqp-bench experiments: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.scaling:
        from hqp_bench.runs.scaling import scaling_main

        return scaling_main(args)
    from hqp_bench.runs.bench import bench_main

    return bench_main(args)


def build_parser() -> argparse.ArgumentParser:
    from hqp_bench.qp.core import CORES
    from hqp_bench.qp.backends import DEFAULT_BACKEND, backend_names

    p = argparse.ArgumentParser(prog="hqp-bench", description="Strict HQP inverse-dynamics "
                                "control with continuous task transitions (Kim et al. 2019).")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="the built-in 2-task reach, headless, with a summary")
    d.add_argument("--backend", default=DEFAULT_BACKEND, choices=backend_names())
    d.set_defaults(func=_cmd_demo)

    r = sub.add_parser("run", help="run scenarios headlessly and record them to MCAP")
    r.add_argument("scenarios", nargs="+", help="scenario files or names of shipped scenarios")
    r.add_argument("--out", help="output .mcap file or directory (default logs/)")
    r.add_argument("--abrupt", action="store_true",
                   help="every transition and avoidance insertion without transition")
    r.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                   help="override a scenario key (validated like the file); repeatable")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--realtime", action="store_true",
                   help="pace the loop at wall-clock 2 kHz; a controller step that misses its "
                   "0.5 ms deadline makes the drives hold the previous torque (docs/plant.md)")
    r.add_argument("--view", action="store_true",
                   help="spawn a Rerun viewer and stream the run to it while it goes")
    r.add_argument("--connect", metavar="ADDR",
                   help="stream the run to a running Rerun viewer (host:port or "
                   "rerun+http://host:port/proxy)")
    r.add_argument("--rrd", metavar="FILE",
                   help="stream the run into this .rrd file while it goes (as --view does)")
    r.set_defaults(func=_cmd_run)

    v = sub.add_parser("validate", help="check scenario files without running them")
    v.add_argument("scenarios", nargs="+")
    v.add_argument("--set", action="append", metavar="KEY.PATH=VALUE")
    v.set_defaults(func=_cmd_validate)

    ls = sub.add_parser("list", help="the shipped scenarios, one line each")
    ls.set_defaults(func=_cmd_list)

    rp = sub.add_parser("report", help="metrics of recorded runs (table, or JSON)")
    rp.add_argument("runs", nargs="+", help="MCAP recordings")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_cmd_report)

    vw = sub.add_parser("view", help="build a Rerun recording of runs (viewer, or --save)")
    vw.add_argument("runs", nargs="+", help="MCAP recordings (overlaid)")
    vw.add_argument("--save", help="write an .rrd file instead of opening the viewer")
    vw.set_defaults(func=_cmd_view)

    ex = sub.add_parser("experiments", help="the paper's experiments with and without "
                        "transitions, summary and figures (what `make run` does)")
    ex.add_argument("--out", default="logs")
    ex.add_argument("--quiet", action="store_true")
    ex.set_defaults(func=_cmd_experiments)
    from hqp_bench.io.compare import add_compare_arguments, compare_main
    from hqp_bench.io.golden import add_golden_arguments, golden_main

    c = sub.add_parser("compare", help="compare a run with a golden trace "
                       "(exit 0 within tolerance, 1 regression, 2 bad input)")
    add_compare_arguments(c)
    c.set_defaults(func=compare_main)
    g = sub.add_parser("golden", help="regenerate (or --check) the regression goldens in "
                       "tests/golden (deliberately; tests never do)")
    add_golden_arguments(g)
    g.set_defaults(func=golden_main)

    from hqp_bench.runs.sweep.main import add_sweep_arguments, sweep_main

    sw = sub.add_parser("sweep", help="a campaign: parameter grid, random draws and seeds of one "
                        "scenario, in parallel (processes or Ray), resumable (docs/campaigns.md)")
    add_sweep_arguments(sw)
    sw.set_defaults(func=sweep_main)

    b = sub.add_parser("bench", help="controller time, QPs per tick and real-time factor of "
                       "every shipped scenario, with and without transitions, per QP backend")
    b.add_argument("--scenario", action="append", help="only these scenarios (repeatable)")
    b.add_argument("--backend", action="append", choices=backend_names(),
                   help=f"backends to compare (default: {', '.join(backend_names())})")
    b.add_argument("--core", action="append", choices=list(CORES),
                   help="HQP cores to compare (repeatable; default: compiled; the first is the "
                   "one the others' torques are compared with)")
    b.add_argument("--duration", type=float, help="shorten every run to this many seconds")
    b.add_argument("--json", help="also write the figures to this JSON file")
    b.add_argument("--quiet", action="store_true")
    b.add_argument("--scaling", action="store_true", help="instead: the scaling benchmark of "
                   "HierarchicalQP.solve over DoF, levels and inequalities (docs/performance.md)")
    b.add_argument("--sizes", help="--scaling: comma-separated n (default 7,14,28,56)")
    b.add_argument("--levels", help="--scaling: comma-separated level counts (default 1,2,3,5,8,12)")
    b.add_argument("--budget", type=float, help="--scaling: timing seconds per point (default 0.25)")
    b.add_argument("--plot", help="--scaling: also write the log-log figure to this PNG")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
