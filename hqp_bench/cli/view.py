"""``hqp-bench view``: a Rerun recording of runs (viewer, or ``--save``)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    vw = sub.add_parser("view", help="build a Rerun recording of runs (viewer, or --save)")
    vw.add_argument("runs", nargs="+", help="MCAP recordings (overlaid)")
    vw.add_argument("--save", help="write an .rrd file instead of opening the viewer")
    vw.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.viz.view import view_main

    return view_main(args.runs, args.save)
