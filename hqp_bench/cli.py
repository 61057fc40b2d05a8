"""The ``hqp-bench`` command line."""

from __future__ import annotations

import argparse
import sys


def _cmd_demo(args: argparse.Namespace) -> int:
    from hqp_bench.demo import reach_demo, summarise

    trace = reach_demo(backend=args.backend)
    print("2-task reach: EE +10 cm in x (T1) ≺ posture (T2), 2 s at 2 kHz")
    print(summarise(trace))
    return 0 if not trace.error else 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hqp-bench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="run the built-in 2-task reach headlessly and print a summary")
    d.add_argument("--backend", default="proxsuite", choices=["proxsuite", "quadprog"])
    d.set_defaults(func=_cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
