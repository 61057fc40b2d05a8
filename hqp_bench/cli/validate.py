"""``hqp-bench validate``: check scenario files without running them."""

from __future__ import annotations

import argparse
import sys

from hqp_bench.cli.exits import EXIT_BAD_INPUT, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("validate", help="check scenario files without running them")
    v.add_argument("scenarios", nargs="+")
    v.add_argument("--set", action="append", metavar="KEY.PATH=VALUE")
    v.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    code = EXIT_OK
    for name in args.scenarios:
        try:
            sc = load_scenario(resolve_scenario(name), args.set or [])
            print(f"{sc.source}: ok ({sc.name}, {sc.duration:g} s, {len(sc.tasks)} tasks, "
                  f"{len(sc.events)} events)")
        except (ScenarioError, FileNotFoundError) as exc:
            print(str(exc), file=sys.stderr)
            code = EXIT_BAD_INPUT
    return code
