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
    ex.add_argument("--out", default="logs", metavar="DIR",
                    help="where the recordings, summary.md and the figures go (default logs/)")
    ex.add_argument("--quiet", action="store_true",
                    help="no progress (bar on a terminal, else a line every 10 s); the "
                    "summary of each run is printed still")
    ex.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.runs.report import run_experiments

    sigterm_as_interrupt()
    try:
        return run_experiments(out=Path(args.out), quiet=args.quiet)
    except KeyboardInterrupt:
        print("hqp-bench experiments: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
