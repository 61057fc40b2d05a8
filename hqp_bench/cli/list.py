"""``hqp-bench list``: the shipped scenarios, one line each."""

from __future__ import annotations

import argparse

from hqp_bench.cli.exits import EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    ls = sub.add_parser("list", help="the shipped scenarios, one line each")
    ls.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.scenario.loading import list_scenarios

    for name, desc in list_scenarios():
        print(f"{name:14s} {' '.join(str(desc).split())}")
    return EXIT_OK
