"""``hqp-bench compare``: a run against a golden trace (:mod:`hqp_bench.io.compare`)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    from hqp_bench.io.compare import add_compare_arguments, compare_main

    c = sub.add_parser("compare", help="compare a run with a golden trace "
                       "(exit 0 within tolerance, 1 regression, 2 bad input)")
    add_compare_arguments(c)
    c.set_defaults(func=compare_main)
