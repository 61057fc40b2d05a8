"""``hqp-bench list``: the shipped scenarios, one line each; then the scaling scenarios and
the sweep files, each under the command that takes it."""

from __future__ import annotations

import argparse

from hqp_bench.exits import EXIT_OK

#: the shipped subfolders besides the paper's scenarios: (folder, heading)
SECTIONS = (("iiwa14", "the four experiments on the KUKA LBR iiwa 14-like arm (hqp-bench run "
                       "iiwa14/NAME; experiments --robot iiwa14; docs/plant.md)"),
            ("scaling", "generated n-DoF chains (hqp-bench run scaling/NAME; docs/performance.md)"),
            ("sweeps", "sweep files (hqp-bench sweep sweeps/NAME; docs/campaigns.md)"))


def add_parser(sub: argparse._SubParsersAction) -> None:
    ls = sub.add_parser("list", help="the shipped scenarios (hqp-bench run NAME), the scaling "
                        "scenarios and the sweep files, one line each")
    ls.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.scenario.loading import SCENARIOS_DIR, list_scenarios

    for name, desc in list_scenarios():
        print(f"{name:14s} {' '.join(str(desc).split())}")
    for folder, heading in SECTIONS:
        entries = list_scenarios(SCENARIOS_DIR / folder)
        if not entries:
            continue
        stems = sorted(p.stem for p in (SCENARIOS_DIR / folder).glob("*.yaml"))
        print(f"\n{heading}:")
        for stem, (_, desc) in zip(stems, entries):  # both sorted by file name
            print(f"  {folder + '/' + stem:28s} {' '.join(str(desc).split())}")
    return EXIT_OK
