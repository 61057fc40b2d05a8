"""``hqp-bench sweep``: run a campaign, resumably, and write its results and summary.

Exit codes: 0 every variant ran (``ok`` or ``fallback``), 1 some variant failed, 2 bad input
(nothing ran), 130 interrupted (every finished row kept; rerun the same command to resume).
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import time
from pathlib import Path

from hqp_bench.runs.sweep.spec import (ENGINES, RECORD_MODES, Campaign, CampaignError, PlotSpec, expand,
                                  grid_axis, is_sweep_file, load_sweep_file, random_key, validate)

from hqp_bench.exits import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK,
                             INTERRUPT_SIGNALS, held_interrupts, sigterm_as_interrupt)


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="a scenario (file or shipped name), or a sweep file "
                   "(a YAML with a 'scenario' key; docs/campaigns.md)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="fix a scenario key for every variant; repeatable")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a key over values (Cartesian product of all --grid); repeatable")
    p.add_argument("--random", action="append", default=[], metavar="KEY=DIST",
                   help="draw a key per seed: uniform(a,b), normal(mu,sigma), choice(a,b,c)")
    p.add_argument("--seeds", type=int, metavar="N",
                   help="repeat every variant with plant.seed 0..N-1 (noise and draws)")
    p.add_argument("--random-seed", type=int, metavar="S", help="seed of the --random draws (default 0)")
    p.add_argument("--workers", type=int, metavar="N", help="parallel runs (default: the cores)")
    p.add_argument("--engine", choices=ENGINES, help="processes (default) or ray")
    p.add_argument("--ray-address", metavar="ADDR", help="an existing Ray cluster (with --engine ray)")
    p.add_argument("--record", choices=RECORD_MODES,
                   help="MCAP recordings in DIR/runs/: all, none, or failed (default)")
    p.add_argument("--plot", action="append", metavar="METRIC",
                   help="metric of the summary figure (default max_dtau); repeatable")
    p.add_argument("--out", metavar="DIR", help="results directory (resumable; default "
                   "logs/sweeps/<sweep file or scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def campaign_from_args(args: argparse.Namespace) -> Campaign:
    path = Path(args.scenario)
    if not path.exists():  # a shipped sweep file by name (hqp-bench list): sweeps/push_robustness
        from hqp_bench.scenario.loading import resolve_scenario

        if is_sweep_file(resolve_scenario(args.scenario)):
            path = resolve_scenario(args.scenario)
    if is_sweep_file(path):
        camp = load_sweep_file(path)
    else:
        from hqp_bench.scenario.loading import resolve_scenario

        scen = resolve_scenario(args.scenario)
        if not scen.is_file():
            if scen.exists():  # a FIFO, a device, a folder: say what it is
                from hqp_bench.io.files import InputFileError, check_input_file

                try:
                    check_input_file(scen, "scenario or sweep file")
                except InputFileError as exc:
                    raise CampaignError(str(exc)) from None
            raise CampaignError(f"{args.scenario}: no such scenario or sweep file")
        camp = Campaign(scenario=scen)
    camp.sets += list(args.set)
    camp.grid += [grid_axis(s) for s in args.grid]
    camp.random += [random_key(s) for s in args.random]
    for name in ("seeds", "random_seed", "workers", "engine", "record"):
        if getattr(args, name) is not None:
            setattr(camp, name, getattr(args, name))
    if args.ray_address:
        camp.ray_address = args.ray_address
    if args.plot:
        camp.plot = PlotSpec(list(args.plot))
    if camp.random_seed < 0:
        raise CampaignError(f"--random-seed: must be >= 0 (got {camp.random_seed})")
    camp.check()
    return camp


def _check_plot(camp: Campaign, variants) -> None:
    from hqp_bench.runs.sweep.results import metric_columns

    allowed = [c for c in metric_columns() if c not in ("error", "interrupted")] + ["wall_s"]
    tasks = {t.name for v in variants for t in v.scenario.tasks}
    for m in camp.plot.metrics:
        if m in allowed or (m.startswith("tracking_rms.") and m.partition(".")[2] in tasks):
            continue
        import difflib

        close = difflib.get_close_matches(m, allowed, n=1)
        raise CampaignError(f"--plot {m}: unknown metric{'; did you mean ' + repr(close[0]) + '?' if close else ''}"
                            f" (metrics: {', '.join(allowed)}, tracking_rms.<task>)")


def _validation_progress(every_s: float = 2.0):
    """A progress callback for the validation of many variants: one line on stderr every
    ``every_s`` seconds once it has taken that long (a small campaign prints nothing)."""
    t0 = time.monotonic()
    last = [t0]

    def progress(k: int, n: int) -> None:
        now = time.monotonic()
        if now - last[0] >= every_s:
            last[0] = now
            print(f"hqp-bench sweep: validating variant {k + 1} of {n} ({now - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    return progress


def sweep_main(args: argparse.Namespace) -> int:
    prog = "hqp-bench sweep"
    try:
        camp = campaign_from_args(args)
        variants = expand(camp)
        validate(camp, variants, progress=None if args.quiet else _validation_progress())
        _check_plot(camp, variants)
        if camp.engine == "ray":
            from hqp_bench.runs.sweep.engines import RAY_MISSING, ray_available

            if not ray_available():
                raise CampaignError(RAY_MISSING)
        out = Path(args.out) if args.out else Path("logs") / "sweeps" / Path(camp.source or camp.scenario).stem
        return run_campaign(camp, variants, out, quiet=args.quiet,
                            command=" ".join(["hqp-bench", "sweep", *map(shlex.quote, sys.argv[2:])])
                            if sys.argv[1:2] == ["sweep"] else "hqp-bench sweep " + args.scenario)
    except CampaignError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # before anything ran (validation)
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def run_campaign(camp: Campaign, variants, out: Path, quiet: bool = False, command: str = "") -> int:
    """Run the variants not yet complete in ``out``; write the results; the exit code."""
    from hqp_bench.runs.sweep import engines, results, summary, worker

    prog = "hqp-bench sweep"
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out}: is a file, not a directory")
    old = results.read_journal(out)
    current = {v.hash for v in variants}
    foreign = [h for h in old if h not in current]
    if foreign:
        raise CampaignError(f"--out {out}: holds {len(foreign)} result(s) of another campaign "
                            "(a different scenario, grid or seeds); use another directory")
    try:  # the output folder and its journal before anything runs
        journal = results.Journal(out)
    except OSError as exc:
        raise CampaignError(f"--out {out}: cannot be written ({exc.strerror or exc})") from None
    rows = {h: r for h, r in old.items() if r.get("status") in results.COMPLETE}
    todo = []
    seen: set[str] = set()
    for v in variants:
        if v.hash in rows or v.hash in seen:
            continue  # complete, or the same scenario twice in this campaign: run once
        seen.add(v.hash)
        todo.append(v)
    record_dir = out / "runs"
    tasks = [worker.make_task(v, str(record_dir / f"{v.hash}.mcap") if camp.record != "none" else None,
                              camp.record, command) for v in todo]
    n_skip = len(variants) - len(todo)
    workers = camp.workers or engines.default_workers()
    campaign = camp.describe() | {"variants": len(variants), "engine": camp.engine}

    def write_outputs(interrupted: bool, wall: float | None) -> None:
        columns, out_rows = results.assemble(variants, rows, camp.keys)
        results.write_tables(out, columns, out_rows, campaign)
        summary.write_summary(out, campaign, columns, out_rows, [a.key for a in camp.grid], camp.keys,
                              camp.plot, len(variants), command, wall, interrupted)

    old_handlers = {sig: signal.getsignal(sig) for sig in INTERRUPT_SIGNALS}
    sigterm_as_interrupt()  # SIGTERM and SIGHUP end the sweep like Ctrl-C
    from hqp_bench.runs.progress import Progress

    # a bar on a terminal, else a plain line every few seconds (none with --quiet)
    bar = Progress(len(variants), "sweep", unit="variant", initial=n_skip, dynamic_ncols=True,
                   text=lambda n, total, post: f"{n:g} of {total:g} variants done"
                   + (f", {post}" if post else ""), every=float("inf") if quiet else 10.0,
                   tty=False if quiet else None)
    if not quiet and n_skip:
        bar.write(f"{prog}: {n_skip} of {len(variants)} variants already complete in {out}")
    failed = 0
    t0 = time.perf_counter()
    interrupted = False
    try:
        if camp.engine == "ray":
            gen = engines.ray_tasks(tasks, camp.workers, camp.ray_address, quiet=quiet)
        else:
            gen = engines.processes(tasks, workers)
        try:
            for row in gen:
                if row.get("interrupted"):
                    continue
                journal.add(row)
                rows[row["hash"]] = row
                failed += row["status"] == "failed"
                bar.update(bar.n + 1, f"failed {failed}")
        finally:
            gen.close()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        journal.close()
        bar.close()
    wall = time.perf_counter() - t0
    # the journal is the record: a row written just before a Ctrl-C counts too
    rows.update({h: r for h, r in results.read_journal(out).items() if h in current})
    try:  # a signal now waits until results.csv, summary.md and the figure are written
        with held_interrupts():
            write_outputs(interrupted, wall)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
    n_done = sum(1 for v in variants if v.hash in rows)
    n_failed = sum(1 for v in variants if rows.get(v.hash, {}).get("status") == "failed")
    if interrupted:
        print(f"{prog}: interrupted: {n_done} of {len(variants)} variants done, kept in {out}; "
              "rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{prog}: {len(variants)} variant{'s' if len(variants) != 1 else ''} ({len(todo)} run, "
          f"{n_skip} already complete), "
          f"{n_failed} failed, {wall:.1f} s -> {out / 'results.csv'}, {out / 'summary.md'}")
    return EXIT_FAILED if n_failed else EXIT_OK
