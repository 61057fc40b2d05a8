"""``hqp-bench experiments``: the paper's experiments with and without transitions, summary
and figures (what ``make run`` does)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hqp_bench.exits import EXIT_INTERRUPTED, sigterm_as_interrupt


def add_parser(sub: argparse._SubParsersAction) -> None:
    ex = sub.add_parser("experiments", help="the paper's experiments with and without "
                        "transitions, summary and figures (what `make run` does)")
    ex.add_argument("--out", default=None, metavar="DIR",
                    help="where the recordings, summary.md and the figures go (default logs/; "
                    "logs/<robot>/ with --robot)")
    ex.add_argument("--robot", default="panda", choices=("panda", "iiwa14"),
                    help="the arm: panda (the paper's experiments, scenarios/*.yaml) or iiwa14 "
                    "(the same four on the KUKA LBR iiwa 14-like arm, scenarios/iiwa14/)")
    ex.add_argument("--quiet", action="store_true",
                    help="no progress (bar on a terminal, else a line every 10 s); the "
                    "summary of each run is printed still")
    ex.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.runs.report import experiments_on, run_experiments

    sigterm_as_interrupt()
    try:
        out = Path(args.out) if args.out is not None else (
            Path("logs") if args.robot == "panda" else Path("logs") / args.robot)
        return run_experiments(out=out, quiet=args.quiet,
                               experiments=experiments_on(args.robot))
    except KeyboardInterrupt:
        print("hqp-bench experiments: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
