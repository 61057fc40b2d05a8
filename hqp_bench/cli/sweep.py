"""``hqp-bench sweep``: a campaign of one scenario (:mod:`hqp_bench.runs.sweep`)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    from hqp_bench.runs.sweep.main import add_sweep_arguments, sweep_main

    sw = sub.add_parser("sweep", help="a campaign: parameter grid, random draws and seeds of one "
                        "scenario, in parallel (processes or Ray), resumable (docs/campaigns.md)")
    add_sweep_arguments(sw)
    sw.set_defaults(func=sweep_main)
