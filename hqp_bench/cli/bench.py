"""``hqp-bench bench``: controller time, QPs per tick and real-time factor per scenario and QP
backend, or (``--scaling``) the scaling benchmark of the HQP solve."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    from hqp_bench.qp.backends import backend_names
    from hqp_bench.kernels.build import CORES

    b = sub.add_parser("bench", help="controller time, QPs per tick and real-time factor of "
                       "every shipped scenario, with and without transitions, per QP backend")
    b.add_argument("--scenario", action="append", help="only these scenarios (repeatable)")
    b.add_argument("--backend", action="append", choices=backend_names(),
                   help=f"backends to compare (default: {', '.join(backend_names())})")
    b.add_argument("--core", action="append", choices=list(CORES),
                   help="HQP cores to compare (repeatable; default: compiled; the first is the "
                   "one the others' torques are compared with)")
    b.add_argument("--duration", type=float, help="shorten every run to this many seconds")
    b.add_argument("--json", help="also write the figures to this JSON file")
    b.add_argument("--quiet", action="store_true",
                   help="no progress (bar on a terminal, else a line every 10 s; with --scaling: "
                   "no line per point)")
    b.add_argument("--scaling", action="store_true", help="instead: the scaling benchmark of "
                   "HierarchicalQP.solve over DoF, levels and inequalities (docs/performance.md)")
    b.add_argument("--sizes", help="--scaling: comma-separated n (default 7,14,28,56)")
    b.add_argument("--levels", help="--scaling: comma-separated level counts (default 1,2,3,5,8,12)")
    b.add_argument("--budget", type=float, help="--scaling: timing seconds per point (default 0.25)")
    b.add_argument("--plot", help="--scaling: also write the log-log figure to this PNG")
    b.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.io.files import check_output_file

    # the output's place before minutes of benchmark, not after (a one-line OSError, exit 2);
    # a folder is not made for it (--scaling checks its --json and --plot itself)
    if args.json and not args.scaling:
        check_output_file(args.json, "--json file", make_folder=False)
    if args.duration is not None and not args.duration >= 0.0005:  # NaN too: one tick at least
        print(f"hqp-bench bench: --duration {args.duration:g}: must be >= 0.0005 s (one tick)",
              file=sys.stderr)
        return 2
    if args.scaling:
        from hqp_bench.runs.scaling import scaling_main

        return scaling_main(args)
    from hqp_bench.runs.bench import bench_main

    return bench_main(args)
