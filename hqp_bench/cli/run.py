"""``hqp-bench run``: run scenarios headlessly and record them to MCAP (optionally paced at
wall-clock rate, optionally streamed live to Rerun)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hqp_bench.cli.exits import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK,
                                 sigterm_as_interrupt)


def add_parser(sub: argparse._SubParsersAction) -> None:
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
    r.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.qp.core import CoreUnavailable
    from hqp_bench.runs.listeners import ListenerError, ListenerStartError
    from hqp_bench.runs.runner import run_scenario, summary_line
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.viz.live import live_listener

    sigterm_as_interrupt()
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
                               realtime=True if args.realtime else None,
                               add_listeners=[live_listener(**live)] if live else ())
        except ScenarioError as exc:
            print(f"hqp-bench run: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except ListenerError as exc:  # the recorder failed mid-run (a full disk): kept so far
            print(f"hqp-bench run: {exc}; the recording is kept up to its last batch written",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        except (OSError, ListenerStartError, CoreUnavailable) as exc:
            # a missing file, an output path that cannot be written, no compiled core
            print(f"hqp-bench run: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("hqp-bench run: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        print(summary_line(res))
        if live.get("rrd") and Path(live["rrd"]).is_file():
            from hqp_bench.viz.viewer import open_command

            print(f"  live stream -> {live['rrd']} (open with: {open_command(live['rrd'])})")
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
        from hqp_bench.viz.viewer import cannot_spawn

        why = cannot_spawn()
        if why:  # at once, not after the viewer's own log and a wait
            print(f"hqp-bench run: --view: cannot open the Rerun viewer: {why}; running without "
                  f"it (--rrd FILE streams the run into a file to open elsewhere)",
                  file=sys.stderr)
        else:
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
