"""``hqp-bench validate``: check scenario files without running them."""

from __future__ import annotations

import argparse
import sys

from hqp_bench.exits import EXIT_BAD_INPUT, EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("validate", help="check scenario files without running them")
    v.add_argument("scenarios", nargs="+", help="scenario files, names of shipped scenarios, "
                   "or sweep files")
    v.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                   help="override a scenario key (validated like the file); repeatable")
    v.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from hqp_bench.runs.sweep.spec import CampaignError, is_sweep_file
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    code = EXIT_OK
    for name in args.scenarios:
        try:
            path = resolve_scenario(name)
            if is_sweep_file(path):
                print(_validate_sweep(path, args.set))
                continue
            sc = load_scenario(path, args.set or [])
            nt, ne = len(sc.tasks), len(sc.events)
            print(f"{sc.source}: ok ({sc.name}, {sc.duration:g} s, {nt} task{'s' * (nt != 1)}, "
                  f"{ne} event{'s' * (ne != 1)})")
        except (ScenarioError, CampaignError, FileNotFoundError) as exc:
            print(str(exc), file=sys.stderr)
            code = EXIT_BAD_INPUT
    return code


def _validate_sweep(path, overrides) -> str:
    """A sweep file (docs/campaigns.md): every variant validated as the campaign would."""
    from hqp_bench.runs.sweep.spec import CampaignError, expand, load_sweep_file, validate

    if overrides:
        raise CampaignError(f"{path}: a sweep file sets its keys under 'set:'; --set applies to "
                            f"scenario files (or use hqp-bench sweep {path} --set ...)")
    camp = load_sweep_file(path)
    variants = expand(camp)
    validate(camp, variants)
    return (f"{path}: ok (a sweep of {camp.scenario.name}, {len(variants)} variants; run it "
            f"with hqp-bench sweep)")
