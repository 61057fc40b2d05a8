"""The ``hqp-bench`` parser and dispatch: every command module adds its subcommand, in the
order of :data:`COMMANDS` (the order of ``hqp-bench --help``)."""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

#: the command modules (``hqp_bench.cli.<name>``), each with ``add_parser(subparsers)``
COMMANDS = ("demo", "run", "validate", "list", "report", "view", "experiments", "compare",
            "golden", "sweep", "bench")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hqp-bench", description="Strict HQP inverse-dynamics "
                                "control with continuous task transitions (Kim et al. 2019).")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        import_module(f"hqp_bench.cli.{name}").add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
