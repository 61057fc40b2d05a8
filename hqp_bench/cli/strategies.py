"""``hqp-bench strategies``: every transition strategy on every scenario, in parallel on the
campaign engine; ``strategies.csv``, a markdown table and a figure (docs/transitions.md,
"Strategies side by side")."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hqp_bench.exits import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("strategies", help="every transition strategy on every scenario: "
                       "strategies.csv, strategies.md and strategies.png")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario files or shipped names (default: those of `make run`)")
    p.add_argument("--out", default="logs/strategies", metavar="DIR",
                   help="where the table and the figure go (default logs/strategies)")
    p.add_argument("--strategy", action="append", metavar="NAME",
                   help="only these strategies (repeatable; default: every registered one)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario key for every run (repeatable; e.g. duration=2)")
    p.add_argument("--workers", type=int, metavar="N", help="parallel runs (default: the cores)")
    p.add_argument("--record", action="store_true", help="keep each run's MCAP in DIR/runs/")
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.io.files import OutputPlaceError
    from hqp_bench.runs.strategies import default_scenarios, markdown_table, run_strategies
    from hqp_bench.runs.sweep.engines import default_workers
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.transition.strategies import STRATEGIES

    prog = "hqp-bench strategies"
    if args.workers is not None and args.workers < 1:
        print(f"{prog}: --workers: must be >= 1 (got {args.workers})", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in args.strategy or ():
        if name not in STRATEGIES:
            print(f"{prog}: --strategy {name}: unknown strategy (choose from "
                  f"{', '.join(STRATEGIES)})", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        pairs = run_strategies(args.scenarios or default_scenarios(), Path(args.out),
                               args.workers or default_workers(), args.strategy, args.record,
                               args.set)
    except (ScenarioError, OutputPlaceError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(markdown_table(pairs))
    print(f"strategies: {Path(args.out) / 'strategies.csv'}, strategies.md, strategies.png")
    failed = [f"{p.scenario}/{p.strategy}" for p in pairs if p.row.get("status") == "failed"]
    if failed:
        print(f"{prog}: runs with errors: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
