"""``hqp-bench golden``: regenerate (or ``--check``) the regression goldens
(:mod:`hqp_bench.runs.golden`)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    from hqp_bench.runs.golden import add_golden_arguments, golden_main

    g = sub.add_parser("golden", help="regenerate (or --check) the regression goldens in "
                       "tests/golden (deliberately; tests never do)")
    add_golden_arguments(g)
    g.set_defaults(func=golden_main)
