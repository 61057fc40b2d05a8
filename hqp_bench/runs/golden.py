"""The golden cases: every shipped scenario with and without transitions, shortened for CI.

``hqp-bench golden`` (``make golden``) regenerates ``tests/golden/<case>.npz`` deliberately;
the tests only ever read them (``tests/runs/test_regression.py``). ``hqp-bench golden --check``
re-runs the cases and compares them with their goldens (what the tests do, without pytest).
Each case is cut to the shortest duration that still contains what the scenario is about;
see :data:`GOLDEN_CASES` and docs/regression.md.
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from hqp_bench.io.compare import DEFAULT_DECIMATION, Report, compare, load_golden, save_golden
from hqp_bench.resources import checkout_root

__all__ = ["GoldenCase", "GOLDEN_CASES", "GOLDEN_DIR", "case_by_name", "run_case", "make_golden",
           "check_case", "goldens_from_runs", "golden_main", "add_golden_arguments"]

#: where the shipped goldens live (in the source checkout; from an installed copy: ./tests/golden)
GOLDEN_DIR = (checkout_root() or Path()) / "tests" / "golden"
GOLDEN_COMMAND = "hqp-bench golden  (make golden)"


@dataclass(frozen=True)
class GoldenCase:
    """One regression case: a scenario, with or without transitions, run for ``duration`` s."""

    scenario: str  # shipped scenario name or path
    abrupt: bool
    duration: float  # s of simulated time (shortened from the scenario's for CI)
    covers: str  # what happens inside the window (why this duration)
    overrides: tuple[str, ...] = ()
    decimation: int = DEFAULT_DECIMATION
    # the drives' reflexes (docs/plant.md): the abrupt cases pin the controller's trace through
    # steps that would trip the Panda's torque-rate reflex and end it, so they run without
    reflexes: bool = True

    @property
    def run_overrides(self) -> list[str]:
        """The overrides a run of the case uses: its own, and the reflexes off if so."""
        from hqp_bench.scenario.drives import REFLEXES_OFF

        return list(self.overrides) + ([] if self.reflexes else [REFLEXES_OFF])

    @property
    def name(self) -> str:
        stem = Path(self.scenario).stem if ("/" in self.scenario or self.scenario.endswith(
            (".yaml", ".yml"))) else self.scenario
        return stem + ("-abrupt" if self.abrupt else "")

    @property
    def filename(self) -> str:
        return f"{self.name}.npz"

    def path(self, directory: str | Path | None = None) -> Path:
        return Path(directory if directory is not None else GOLDEN_DIR) / self.filename


#: Every shipped scenario with its continuous transitions and with ``--abrupt``.
#: Durations (simulated seconds) were chosen from full runs: each window contains the
#: scenario's defining event(s). Wall time of the whole set: docs/regression.md.
GOLDEN_CASES: tuple[GoldenCase, ...] = (
    GoldenCase("joint_limit", False, 2.5,
               "EE move from 0.5 s; joint-1 limit row inserted at 1.806 s and blended in"),
    GoldenCase("joint_limit", True, 2.5,
               "EE move from 0.5 s; joint-1 limit row switched in at 1.806 s", reflexes=False),
    GoldenCase("obstacle", False, 2.0,
               "EE move from 0.5 s; the link3_c1-ball row inserted at 1.251 s and blended in"),
    GoldenCase("obstacle", True, 2.0,
               "the same row switched in abruptly at 1.251 s", reflexes=False),
    GoldenCase("singularity", False, 4.5,
               "ellipse from 0.5 s; the singular direction starts being removed at 3.89 s "
               "(β down to 0.24 by 4.5 s)"),
    GoldenCase("singularity", True, 4.5,
               "ellipse from 0.5 s; the singular direction switched (with hysteresis) from "
               "4.04 s", reflexes=False),
    GoldenCase("swap3", False, 6.5,
               "the whole first 3-task reordering (0-5 s) and the start of the second (6 s)"),
    GoldenCase("swap3", True, 6.5,
               "first reordering switched at 0 s, second at 6 s", reflexes=False),
    GoldenCase("swap_deep", False, 2.5,
               "shoulder and wrist swapped under the EE hold from 1 s (half-way at 2.5 s)"),
    GoldenCase("swap_deep", True, 2.5,
               "shoulder and wrist swapped at 1 s", reflexes=False),
    GoldenCase("replace", False, 5.2,
               "ee replaced by reach 1-3 s, wrist removed 4-5 s"),
    GoldenCase("replace", True, 5.2,
               "ee replaced by reach at 1 s, wrist removed at 4 s",
               reflexes=False),
    GoldenCase("swap_limits", False, 4.2,
               "joint-1 limit row blended in from 1.96 s; wrist swapped above ee 2.5-4 s"),
    GoldenCase("swap_limits", True, 4.2,
               "joint-1 limit row switched in at 1.96 s; wrist swapped above ee at 2.5 s",
               reflexes=False),
)


def case_by_name(name: str) -> GoldenCase:
    for c in GOLDEN_CASES:
        if c.name == name:
            return c
    raise KeyError(f"no golden case {name!r} (cases: {', '.join(c.name for c in GOLDEN_CASES)})")


def _scenario_sha256(case: GoldenCase) -> str:
    from hqp_bench.scenario.loading import resolve_scenario

    try:
        return hashlib.sha256(resolve_scenario(case.scenario).read_bytes()).hexdigest()
    except (OSError, FileNotFoundError):
        return ""


def run_case(case: GoldenCase):
    """Run one case headlessly (no recording); returns its :class:`~hqp_bench.signals.trace.Trace`."""
    from hqp_bench.runs.runner import run_scenario

    return run_scenario(case.scenario, overrides=case.run_overrides, abrupt=case.abrupt,
                        record=False, duration=case.duration).trace


def case_meta(case: GoldenCase, argv: Sequence[str] | None = None) -> dict[str, Any]:
    from hqp_bench.io.record import provenance

    prov = provenance()
    return {
        "case": case.name,
        "scenario": case.scenario,
        "scenario_sha256": _scenario_sha256(case),
        "overrides": list(case.overrides),
        "reflexes": case.reflexes,
        "abrupt": case.abrupt,
        "duration": case.duration,
        "decimation": case.decimation,
        "covers": case.covers,
        "hqp_bench_version": prov.get("hqp_bench_version", ""),
        "git_commit": prov.get("git_commit", ""),
        "command": GOLDEN_COMMAND,
        "command_line": " ".join(argv if argv is not None else sys.argv),
    }


def make_golden(case: GoldenCase, directory: str | Path | None = None,
                argv: Sequence[str] | None = None) -> tuple[Path, float]:
    """Run ``case`` and write its golden; returns (path, wall seconds of the run).
    Refuses (RuntimeError) to write a golden of a run that ended with an error."""
    t0 = time.perf_counter()
    tr = run_case(case)
    wall = time.perf_counter() - t0
    if tr.error:
        raise RuntimeError(f"{case.name}: the run failed ({tr.error}); no golden written")
    path = save_golden(tr, case.path(directory), case_meta(case, argv),
                       decimation=case.decimation)
    return path, wall


def check_case(case: GoldenCase, directory: str | Path | None = None, trace: Any = None,
               **compare_kw: Any) -> Report:
    """Run ``case`` (or take ``trace``) and compare it with its golden."""
    golden = load_golden(case.path(directory))
    tr = run_case(case) if trace is None else trace
    rep = compare(tr, golden, **compare_kw)
    rep.run_label = f"{case.name} (this checkout)"
    made = golden.meta.get("scenario_sha256")
    now = _scenario_sha256(case)
    if made and now and made != now:
        rep.notes.append(f"the scenario file changed since the golden was made: if that is "
                         f"intended, regenerate with `make golden` ({GOLDEN_COMMAND})")
    if not rep.ok:
        rep.notes.append("an intended change? regenerate the goldens with `make golden` and "
                         "commit tests/golden/ with the change")
    return rep


# --------------------------------------------------------------------------- command line


def add_golden_arguments(p: Any) -> Any:
    """The options of ``hqp-bench golden`` on an argparse (sub)parser."""
    p.add_argument("cases", nargs="*", help="case names (default: all; see --list)")
    p.add_argument("--out", default=None, help=f"directory of the goldens (default {GOLDEN_DIR})")
    p.add_argument("--check", action="store_true",
                   help="compare fresh runs with the goldens instead of regenerating them")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--jobs", type=int, default=1, help="cases run in parallel (processes)")
    p.add_argument("--from", dest="from_runs", nargs="+", default=None, metavar="RUN.mcap",
                   help="instead: make a golden of each of these recordings (hqp-bench run), "
                   "written to --out (default: the current directory) as <stem>.npz")
    p.add_argument("--decimation", type=int, default=DEFAULT_DECIMATION,
                   help=f"with --from: keep every N-th tick (default {DEFAULT_DECIMATION})")
    if not getattr(p, "epilog", None):
        p.epilog = ("Regenerating the goldens is deliberate: review `hqp-bench golden --check` "
                    "first, then commit tests/golden/ with the change. See docs/regression.md.")
    return p


def goldens_from_runs(runs: Sequence[str | Path], out: str | Path | None = None,
                      decimation: int = DEFAULT_DECIMATION,
                      argv: Sequence[str] | None = None) -> list[Path]:
    """A golden ``<out>/<stem>.npz`` of each MCAP recording (your own scenarios' goldens)."""
    from hqp_bench.io.record import load

    paths = []
    for run in runs:
        tr = load(run)
        if tr.error:
            raise RuntimeError(f"{run}: the run failed ({tr.error}); no golden written")
        m = tr.meta or {}
        meta = {
            "case": Path(run).stem,
            "scenario": m.get("scenario_name", ""),
            "overrides": list(m.get("overrides", [])),
            "abrupt": bool(m.get("abrupt", False)),
            "duration": tr.n_ticks * tr.dt,
            "decimation": int(decimation),
            "source": str(run),
            "run_command_line": m.get("command_line", ""),
            "command": "hqp-bench golden --from",
            "command_line": " ".join(argv if argv is not None else sys.argv),
        }
        dest = Path(out if out is not None else ".") / f"{Path(run).stem}.npz"
        paths.append(save_golden(tr, dest, meta, decimation=decimation))
    return paths


def _one(name: str, out: str | None, check: bool, argv: list[str]) -> tuple[str, bool, str, float]:
    case = case_by_name(name)
    t0 = time.perf_counter()
    if check:
        rep = check_case(case, out)
        return name, rep.ok, rep.format(), time.perf_counter() - t0
    path, wall = make_golden(case, out, argv)
    size = path.stat().st_size
    text = f"{path}  ({case.duration:g} s sim, {wall:.1f} s wall, {size / 1024:.0f} KiB)"
    return name, True, text, wall


def missing_golden(case: GoldenCase, out: str | Path | None) -> str:
    """The one line of ``golden --check`` when ``case`` has no golden file: in the source
    checkout, how to make it; in an installed copy, that the shipped goldens are not installed
    (they live in the checkout's tests/golden/, and `make` is the checkout's) and what to do."""
    where = case.path(out)
    if out is None and checkout_root() is None:
        return (f"{where}: no golden: the shipped goldens are in the source checkout's "
                f"tests/golden/, not in the installed package (nor is `make golden`); give "
                f"--out DIR holding them, or make your own from a run: hqp-bench run "
                f"{case.scenario}{' --abrupt' if case.abrupt else ''} --out {case.name}.mcap && "
                f"hqp-bench golden --from {case.name}.mcap --out DIR, then hqp-bench compare "
                f"RUN.mcap DIR/{case.name}.npz")
    return (f"{where}: no golden (make one: hqp-bench golden {case.name}"
            f"{f' --out {out}' if out is not None else ''}, or `make golden` in the checkout)")


def golden_main(args: Any) -> int:
    """``hqp-bench golden [CASE ...] [--out DIR] [--check] [--list] [--jobs N]`` and
    ``hqp-bench golden --from RUN.mcap ... [--out DIR] [--decimation N]``.

    Regenerates the goldens of :data:`GOLDEN_CASES` (0 ok, 1 a run failed), or with
    ``--check`` compares fresh runs with them (0 all within tolerance, 1 a regression), or
    with ``--from`` makes goldens of recordings; 2 on bad input (unknown case, missing or
    unreadable file). ``args`` attributes other than these are ignored; missing ones take
    their defaults."""
    prog = "hqp-bench golden"
    names = list(getattr(args, "cases", None) or [c.name for c in GOLDEN_CASES])
    out = getattr(args, "out", None)
    check = bool(getattr(args, "check", False))
    jobs = max(1, int(getattr(args, "jobs", 1) or 1))
    from_runs = getattr(args, "from_runs", None)
    decimation = getattr(args, "decimation", None)
    decimation = DEFAULT_DECIMATION if decimation is None else int(decimation)
    for opt, v in (("--decimation", decimation), ("--jobs", getattr(args, "jobs", 1))):
        if v is not None and int(v) < 1:  # 0 would keep no tick (or divide by zero), < 0 likewise
            print(f"{prog}: {opt} must be >= 1 (got {v})", file=sys.stderr)
            return 2
    if from_runs:
        try:
            for path in goldens_from_runs(from_runs, out, decimation):
                print(f"{path}  ({path.stat().st_size / 1024:.0f} KiB)")
        except RuntimeError as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            return 1
        except (FileNotFoundError, ValueError, OSError) as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            return 2
        return 0
    if getattr(args, "list", False):
        for c in GOLDEN_CASES:
            print(f"{c.name:20s} {c.duration:5.2f} s  {c.covers}")
        return 0
    try:
        for n in names:
            c = case_by_name(n)
            if check and not c.path(out).is_file():
                raise FileNotFoundError(missing_golden(c, out))
    except (KeyError, FileNotFoundError) as exc:
        print(f"{prog}: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    argv = list(sys.argv)
    t0 = time.perf_counter()
    code = 0
    try:
        results = []
        if jobs > 1 and len(names) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(jobs, len(names))) as ex:
                futs = [ex.submit(_one, n, out, check, argv) for n in names]
                for f in futs:
                    results.append(f.result())
                    print(results[-1][2], flush=True)
        else:
            for n in names:
                results.append(_one(n, out, check, argv))
                print(results[-1][2], flush=True)
        if not all(ok for _, ok, _, _ in results):
            code = 1
    except RuntimeError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, ValueError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    verb = "checked" if check else "wrote"
    print(f"{prog}: {verb} {len(names)} case{'s' * (len(names) != 1)} in "
          f"{time.perf_counter() - t0:.1f} s wall"
          + ("" if code == 0 else ": REGRESSION"))
    return code
