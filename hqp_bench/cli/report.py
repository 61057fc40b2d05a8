"""``hqp-bench report``: metrics of recorded runs (table, or strict JSON)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hqp_bench.exits import EXIT_BAD_INPUT, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    rp = sub.add_parser("report", help="metrics of recorded runs (table, or JSON)")
    rp.add_argument("runs", nargs="+", help="MCAP recordings")
    rp.add_argument("--json", action="store_true",
                    help="every metric of every run as strict JSON (NaN and inf as null) "
                    "instead of the table")
    rp.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.runs import metrics
    from hqp_bench.io.record import load
    from hqp_bench.runs.report import metrics_table, soft_limited_q1

    rows, q1_limited = {}, set()
    for p in args.runs:
        try:
            tr = load(p)
        except (FileNotFoundError, ValueError) as exc:
            print(f"hqp-bench report: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        rows[Path(p).stem] = metrics.compute(tr)
        if soft_limited_q1(tr):
            q1_limited.add(Path(p).stem)
    if args.json:
        from hqp_bench.io.jsonout import dumps

        print(dumps({k: v.as_dict() for k, v in rows.items()}, indent=2))
    else:
        print(metrics_table(rows, q1_limited=q1_limited))
    return EXIT_OK
