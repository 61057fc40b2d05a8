"""``hqp-bench bench --scaling``: how the cost of one HQP solve grows with levels and DoF (issue 18).

Synthetic but realistic hierarchies, seeded (:func:`synthetic_problem`):

* ``n`` variables (joint accelerations), ``L`` task levels of 6 equality rows each (Jacobian-like:
  singular values from 1 down to 0.03, targets of the size of task accelerations);
* kind ``equality``: only those levels; kind ``inequality``: one more level on top with 2n
  one-sided rows ``±q̈_i <= bound`` (joint-limit-like; ``max(1, n // 7)`` of them cut the
  equality stack's answer, as when a few joints are near a limit);
* torque-limit-like hard rows in every solve: ``-τ_max <= M q̈ + h <= τ_max`` (n two-sided rows,
  2n one-sided; ``M`` an inertia-like SPD matrix; with margin at every level's point of the
  cascade, in both orders of the swap, as on most ticks of the controller, so they are checked
  but do not bind);
* kinds ``transition`` / ``transition_inequality`` (n = 7, L >= 3): the same hierarchies during a
  swap of task levels 2 and 3 at β = 0.5: the blended cascade and the cascades its entries are
  offset by, solved as the controller solves a tick (the compiled core's tick program,
  :class:`~hqp_bench.transition.program_solver.ProgramSolver`; the reference core's
  :class:`~hqp_bench.transition.solver.CascadeSolver`); their target's ratio is taken against
  the plain cascade through the same tick program (``plain_program`` in the JSON), since a
  plain point's ``HierarchicalQP.solve`` keeps its tables and writes no spec.

Every point is timed for every QP backend and every core the installed
:class:`~hqp_bench.qp.hqp.HierarchicalQP` offers (:func:`available_cores`), on ``VARIANTS``
perturbed copies (consecutive "ticks") solved in turn; each solve is one ``perf_counter`` pair
around ``HierarchicalQP.solve`` (or the tick's ``ProgramSolver.solve`` / ``CascadeSolver.solve``). Reported per point: mean, p99, QP
(level) solves and backend calls per solve, and the largest answer difference to the first
core/backend. The physical floor is measured in the same run: ``mj_step`` of the generated
n-DoF chain (:mod:`hqp_bench.model.chain`) and the LAPACK calls of the same factorisations
(:func:`lapack_floor`). The public solver API is timed beside the kernel call it wraps
(:func:`public_api_times`) and beside DAQP's hierarchical mode on the same problems, with and
without binding torque limits (:mod:`.scaling_daqp`; DAQP is the optional extra ``bench``,
without it the table says so). Exponents of time in n and in L are fitted by log-log least squares.

The problems are :mod:`.scaling_problems`, the timing and the floors :mod:`.scaling_timing`, the
DAQP baseline :mod:`.scaling_daqp`, the fits, targets, table and plot :mod:`.scaling_report`; this module runs the points and the CLI.

Figures only: no test asserts a time.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from hqp_bench.io.jsonout import dumps
from hqp_bench.qp.backends import backend_names
from hqp_bench.runs.scaling_problems import (ROWS, SEED, TRANSITION_BETA, VARIANTS,  # noqa: F401
                                             Problem, synthetic_problem, transition_plan)
from hqp_bench.runs.scaling_daqp import daqp_comparison
from hqp_bench.runs.scaling_report import fits, headline_core, plot, table, targets  # noqa: F401
from hqp_bench.runs.scaling_timing import (BUDGET_S, MAX_REPS, MIN_REPS,  # noqa: F401
                                           available_cores, lapack_floor, make_hqp,
                                           measure_point, mujoco_step_time,
                                           naive_cascade_point, public_api_times, solve_once)

SIZES = (7, 14, 28, 56)
LEVEL_COUNTS = (1, 2, 3, 5, 8, 12)
BACKENDS = tuple(backend_names())  # every registered QP backend
TRANSITION_N = 7

__all__ = ["BACKENDS", "BUDGET_S", "LEVEL_COUNTS", "MAX_REPS", "MIN_REPS", "ROWS", "SEED", "SIZES",
           "TRANSITION_BETA", "TRANSITION_N", "VARIANTS", "Problem", "available_cores", "fits",
           "headline_core", "lapack_floor", "make_hqp", "measure_point", "mujoco_step_time",
           "plot", "scaling_bench", "scaling_main", "solve_once", "synthetic_problem", "table",
           "targets", "transition_plan"]

def scaling_bench(sizes=SIZES, level_counts=LEVEL_COUNTS, backends=BACKENDS, cores=None,
                  budget: float = BUDGET_S, min_reps: int = MIN_REPS, max_reps: int = MAX_REPS,
                  progress=None) -> dict:
    """Every point for every core and backend, the floors and the fits (the JSON's content)."""
    from hqp_bench.runs.bench import machine_facts

    cores = tuple(cores or available_cores())
    points = []
    reference_x: dict[tuple, np.ndarray] = {}
    floors = {"mujoco_step_s": {}, "lapack_s": {}}
    for n in sizes:
        floors["mujoco_step_s"][str(n)] = mujoco_step_time(n)
        for L in level_counts:
            for ineq in (False, True):
                problems = synthetic_problem(n, L, ineq)
                if not ineq:
                    floors["lapack_s"][f"{n}x{L}"] = lapack_floor(problems[0])
                kinds = ["inequality" if ineq else "equality"]
                if n == TRANSITION_N and L >= 3:
                    kinds.append("transition_inequality" if ineq else "transition")
                for kind in kinds:
                    for core in cores:
                        for backend in backends:
                            r = measure_point(problems, kind, core, backend, budget, min_reps,
                                              max_reps)
                            x0 = r.pop("_x0")
                            key = (n, L, kind)
                            if key not in reference_x:
                                reference_x[key] = x0
                            r["max_dx_vs_first"] = float(np.abs(x0 - reference_x[key]).max())
                            pt = {"n": n, "levels": L, "kind": kind, "core": core,
                                  "backend": backend, **r}
                            points.append(pt)
                            if progress is not None:
                                progress(pt)
    fit_series = fits(points)
    head = headline_core(cores)
    fit = {"series": fit_series, "core": head, "backend": backends[0]}
    for s in fit_series:
        if s["core"] == head and s["backend"] == backends[0] and s["kind"] == "equality":
            fit.update(exponent_n=s["exponent_n"], exponent_n_range=s["exponent_n_range"],
                       exponent_levels=s["exponent_levels"],
                       exponent_levels_range=s["exponent_levels_range"])
    naive = ([naive_cascade_point(n, 3, budget, min_reps, max_reps) for n in sizes if n >= 28]
             if 3 in level_counts and "proxsuite" in backends else [])
    # the transition point's like without a transition: the plain cascade through the same
    # tick program (HierarchicalQP.solve, the plain point, keeps its tables and writes no spec)
    plain_program = None
    if "compiled" in cores and TRANSITION_N in sizes and 3 in level_counts:
        plain_program = measure_point(synthetic_problem(TRANSITION_N, 3, False), "plain_program",
                                      "compiled", backends[0], budget, min_reps, max_reps)
        x0 = plain_program.pop("_x0")
        plain_program.update(n=TRANSITION_N, levels=3, backend=backends[0], max_dx_vs_plain=float(
            np.abs(x0 - reference_x[(TRANSITION_N, 3, "equality")]).max()))
    return {"scaling": points, "fit": fit, "floor": floors, "cores": list(cores),
            "public_api": public_api_times(), "daqp": daqp_comparison(), "naive_cascade": naive,
            "plain_program": plain_program,
            "backends": list(backends), "machine": machine_facts(),
            "setup": {"rows_per_level": ROWS, "variants": VARIANTS, "budget_s": budget,
                      "min_reps": min_reps, "max_reps": max_reps, "seed": SEED,
                      "transition_beta": TRANSITION_BETA}}


# ------------------------------------------------------------------------------ CLI


def _int_list(text: str, flag: str, minimum: int) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{flag} {text!r}: give comma-separated integers, e.g. 7,14") from None
    if not vals or min(vals) < minimum:
        raise ValueError(f"{flag} {text!r}: every value must be an integer >= {minimum}")
    return vals


def scaling_main(args) -> int:
    """``hqp-bench bench --scaling``: print the table; ``--json`` / ``--plot`` write files."""
    try:
        if getattr(args, "scenario", None) or getattr(args, "duration", None) is not None:
            raise ValueError("--scaling times synthetic hierarchies: it takes no --scenario "
                             "or --duration")
        sizes = _int_list(args.sizes, "--sizes", 2) if args.sizes else SIZES
        levels = _int_list(args.levels, "--levels", 1) if args.levels else LEVEL_COUNTS
        budget = BUDGET_S if args.budget is None else float(args.budget)
        if not (budget >= 0 and math.isfinite(budget)):
            raise ValueError(f"--budget {args.budget}: must be a number of seconds >= 0")
        for flag, p in (("--json", args.json), ("--plot", args.plot)):
            if p and not Path(p).resolve().parent.is_dir():
                raise ValueError(f"{flag} {p}: directory {Path(p).resolve().parent} does not exist")
        if args.plot and (len(set(sizes)) < 2 or len(set(levels)) < 2):  # before the run, not after
            raise ValueError(f"--plot {args.plot}: the figure's lines need at least two --sizes "
                             f"and two --levels (given sizes {','.join(map(str, sizes))}, "
                             f"levels {','.join(map(str, levels))})")
    except ValueError as exc:
        print(f"hqp-bench bench: {exc}", file=sys.stderr)
        return 2
    backends = tuple(args.backend or BACKENDS)

    def progress(p: dict) -> None:
        if not args.quiet:
            print(f"  n={p['n']:3d} L={p['levels']:2d} {p['kind']:22s} {p['core']:10s} "
                  f"{p['backend']:10s} {p['tick_mean_s'] * 1e6:9.1f} µs", file=sys.stderr)

    t0 = time.perf_counter()
    result = scaling_bench(sizes, levels, backends, budget=budget, progress=progress,
                           cores=tuple(args.core) if getattr(args, "core", None) else None)
    result["wall_s"] = time.perf_counter() - t0
    print(table(result))
    print(f"wall time {result['wall_s']:.0f} s")
    if args.json:
        Path(args.json).write_text(dumps(result, indent=2))
    if args.plot:
        print(f"plot: {plot(result, args.plot)}")
    return 0
