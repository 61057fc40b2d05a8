"""``hqp-bench report``: metrics of recorded runs (table, or strict JSON)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hqp_bench.cli.exits import EXIT_BAD_INPUT, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    rp = sub.add_parser("report", help="metrics of recorded runs (table, or JSON)")
    rp.add_argument("runs", nargs="+", help="MCAP recordings")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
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
