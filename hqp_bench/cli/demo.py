"""``hqp-bench demo``: the built-in 2-task reach, headless, with a summary."""

from __future__ import annotations

import argparse

from hqp_bench.exits import EXIT_FAILED, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    from hqp_bench.qp.backends import DEFAULT_BACKEND, backend_names

    d = sub.add_parser("demo", help="the built-in 2-task reach, headless, with a summary")
    d.add_argument("--backend", default=DEFAULT_BACKEND, choices=backend_names(),
                   help=f"QP backend (default {DEFAULT_BACKEND})")
    d.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.runs.demo import reach_demo, summarise

    trace = reach_demo(backend=args.backend)
    print("2-task reach: EE +10 cm in x (T1) ≺ posture (T2), 2 s at 2 kHz")
    print(summarise(trace))
    return EXIT_OK if not trace.error else EXIT_FAILED
