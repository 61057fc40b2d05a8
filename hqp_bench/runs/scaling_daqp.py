"""DAQP's hierarchical mode beside ``HierarchicalQP.solve`` in ``hqp-bench bench --scaling``
(issue 35): the same problems, timed in the same run, and how far DAQP's answer is from ours.

DAQP (Arnström et al., a dual active-set QP solver in C; the optional extra ``bench``:
``pip install 'hqp-bench[bench]'``) solves a hierarchy of soft constraints given as one stacked
``A`` with ``break_points``: rows ``[0, bp[0])`` are hard, rows ``[bp[i-1], bp[i])`` priority level
``i``; with ``H`` and ``f`` None it minimises each level's slacks in turn, then ``||x||``
(``daqp.solve(None, None, A, bupper, blower, sense, break_points=bp)``, DAQP's documented
hierarchical call). Two ways are timed:

* ``daqp``: that call as documented. DAQP scales every row to unit norm, so each level
  minimises ``Σ (w_i / ||a_i||)²``, not ``||w||²`` (Kim et al. eq. 5): a different hierarchy
  wherever a level is not met exactly.
* ``daqp_weighted``: a ``daqp.Model`` (set up once, ``update`` of ``A`` and the bounds and
  ``solve`` per call, ``H = I``, ``f = 0``: the same least-norm objective) with the soft weights
  of every row set to DAQP's own ``rho_soft`` (``soft_weights``): DAQP then minimises the plain
  ``||w||²`` of each level, our hierarchy, to its tolerances.

Both are given the stacked arrays built beforehand (DAQP's input, as ``solve_prebuilt`` of
:func:`~hqp_bench.runs.scaling_timing.public_api_times` is given its Levels), so the time is
the solver's call. On two problem sets of the public API's hierarchy (n = 7, 3 equality levels
of 6 rows, the torque-limit rows hard): the scaling suite's own variants, where the limits do
not bind, and the same with the limits cut to :data:`BINDING_FRACTION` of the largest torque
the cascade without limits asks (:func:`binding_problems`), where they bind. Reported per set
and way: median time a solve, the largest ``|x - x_ours|``, the largest violation of the torque
rows, and the first level whose optimum is lost (its residual ``||w_k||`` above ours by more
than :data:`LEVEL_TOL` relative, every level above it equal).
"""

from __future__ import annotations

import numpy as np

from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.runs.scaling_problems import Problem, synthetic_problem

BINDING_FRACTION = 0.3  # the cut torque limits: this share of the largest free torque
LEVEL_TOL = 1e-6  # a level residual this much (relative, + absolute) above ours is a loss
WAYS = ("daqp", "daqp_weighted")

__all__ = ["BINDING_FRACTION", "LEVEL_TOL", "WAYS", "DaqpHierarchy", "binding_problems",
           "daqp_comparison", "daqp_version", "lost_level"]


def daqp_version() -> str | None:
    """The installed DAQP's version, None without it."""
    try:
        import daqp  # noqa: F401
    except ImportError:
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("daqp")
    except PackageNotFoundError:  # importable but not installed as a distribution
        return "unknown"


def binding_problems(problems: list[Problem], fraction: float = BINDING_FRACTION) -> list[Problem]:
    """``problems`` with their torque limits cut to ``fraction`` of the largest ``|τ|`` that
    the cascade without limits asks (``τ = M x + h``; each variant its own), so that some
    limits bind: the hard rows ``-τ_max - h <= M x <= τ_max - h`` with ``h`` and ``M`` kept."""
    out = []
    for p in problems:
        M, lo, hi = p.hard
        tau_max, h = (hi - lo) / 2.0, -(hi + lo) / 2.0
        x = HierarchicalQP(p.n).solve(p.levels()).x
        cut = np.minimum(tau_max, fraction * np.abs(M @ x + h).max())
        out.append(Problem(p.n, p.tasks, p.limit, (M, -cut - h, cut - h)))
    return out


class DaqpHierarchy:
    """One problem set's hierarchy for DAQP: the hard rows first, then each level (the
    Problem's levels in order), with its break points; :meth:`arrays` stacks a variant,
    :meth:`solve` / :meth:`solve_weighted` solve stacked arrays (see the module docstring)."""

    def __init__(self, problem: Problem) -> None:
        import daqp

        self._daqp = daqp
        sizes = [problem.hard[0].shape[0]] + [lvl.m for lvl in problem.levels()]
        self.m = int(sum(sizes))
        self.break_points = np.cumsum(sizes).astype(np.intc)
        self.sense = np.zeros(self.m, dtype=np.intc)  # every row a (soft) inequality
        self.n = problem.n
        self.model = None

    def arrays(self, problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, bupper, blower): the hard rows, then the levels' rows."""
        M, lo, hi = problem.hard
        levels = problem.levels()
        A = np.ascontiguousarray(np.vstack([M] + [lvl.A for lvl in levels]))
        return (A, np.concatenate([hi] + [lvl.upper for lvl in levels]),
                np.concatenate([lo] + [lvl.lower for lvl in levels]))

    def solve(self, A: np.ndarray, bu: np.ndarray, bl: np.ndarray) -> tuple[np.ndarray, int]:
        """DAQP's documented hierarchical call (rows scaled to unit norm): (x, exit flag)."""
        x, _, flag, _ = self._daqp.solve(None, None, A, bu, bl, self.sense,
                                         break_points=self.break_points)
        return x, int(flag)

    def solve_weighted(self, A: np.ndarray, bu: np.ndarray,
                       bl: np.ndarray) -> tuple[np.ndarray, int]:
        """The persistent ``daqp.Model`` with every row's soft weight DAQP's ``rho_soft``
        (each level's plain ``||w||²``): (x, exit flag)."""
        d = self.model
        if d is None:
            d = self.model = self._daqp.Model()
            d.setup(np.eye(self.n), np.zeros(self.n), A, bu.copy(), bl.copy(), self.sense.copy(),
                    break_points=self.break_points)
            rho = np.full(self.m, d.settings["rho_soft"])
            d.soft_weights(rho_l=rho, rho_u=rho.copy())
        else:
            d.update(A=A, bupper=bu, blower=bl)
        x, _, flag, _ = d.solve()
        return np.array(x), int(flag)


def lost_level(levels: list[Level], x: np.ndarray, x_ours: np.ndarray,
               tol: float = LEVEL_TOL) -> tuple[int | None, float]:
    """The first level where ``x``'s residual ``||w_k||`` differs from ``x_ours``'s by more
    than ``tol (1 + ||w_k(x_ours)||)`` and how much larger it is (negative: smaller, which only
    a violation of the hard rows, or a wrong ``x_ours``, allows); (None, 0) when none differs."""
    for k, lvl in enumerate(levels):
        mine, ours = np.linalg.norm(lvl.slack(x)), np.linalg.norm(lvl.slack(x_ours))
        if abs(mine - ours) > tol * (1.0 + ours):
            return k, float(mine - ours)
    return None, 0.0


def _violation(problem: Problem, x: np.ndarray) -> float:
    M, lo, hi = problem.hard
    tau = M @ x
    return float(max(0.0, (lo - tau).max(), (tau - hi).max()))


def _in_turn(call, variants: list):
    """A function of no arguments that calls ``call`` on the next variant's arguments."""
    state = [0]

    def one():
        args = variants[state[0] % len(variants)]
        state[0] += 1
        return call(*args)

    return one


def daqp_comparison(n: int = 7, levels: int = 3, reps: int = 400) -> dict:
    """DAQP's hierarchical mode (both ways) and ``HierarchicalQP.solve`` (prebuilt Levels) on
    the free and the binding problem set, timed interleaved in one run (median seconds a
    solve), with DAQP's errors against our answer. ``{"installed": False}`` without DAQP."""
    from hqp_bench.runs.scaling_timing import _interleaved_medians

    version = daqp_version()
    if version is None:
        return {"installed": False}
    free = synthetic_problem(n, levels, False)
    sets = {"limits free": free, "limits binding": binding_problems(free)}
    hqp = HierarchicalQP(n)
    fns, out_sets = {}, []
    for name, problems in sets.items():
        dq = DaqpHierarchy(problems[0])
        built = [(p.levels(), p.hard_level()) for p in problems]
        stacked = [dq.arrays(p) for p in problems]
        ours = [hqp.solve(lv, hard).x for lv, hard in built]
        row = {"set": name, "n": n, "levels": levels, "variants": len(problems),
               "bound_rows": int(max(np.sum((hard.A @ x <= hard.lower + 1e-9)
                                            | (hard.A @ x >= hard.upper - 1e-9))
                                     for (_, hard), x in zip(built, ours))),
               "ours_violation": float(max(_violation(p, x) for p, x in zip(problems, ours)))}
        for way in WAYS:
            call = dq.solve if way == "daqp" else dq.solve_weighted
            dx, viol, flags, lost = 0.0, 0.0, set(), (None, 0.0)
            for p, (lv, _), arrays, x_ours in zip(problems, built, stacked, ours):
                x, flag = call(*arrays)
                flags.add(flag)
                dx = max(dx, float(np.abs(x - x_ours).max()))
                viol = max(viol, _violation(p, x))
                k, gap = lost_level(lv, x, x_ours)
                if k is not None and (lost[0] is None or k < lost[0]
                                      or (k == lost[0] and gap > lost[1])):
                    lost = (k, gap)
            row[f"{way}_max_dx"] = dx
            row[f"{way}_violation"] = viol
            row[f"{way}_exitflags"] = sorted(flags)
            names = [lvl.name for lvl in built[0][0]]
            row[f"{way}_lost_level"] = None if lost[0] is None else names[lost[0]]
            row[f"{way}_lost_by"] = lost[1]
        out_sets.append(row)
        fns[(name, "ours")] = _in_turn(lambda lv, hard: hqp.solve(lv, hard).x, built)
        fns[(name, "daqp")] = _in_turn(dq.solve, stacked)
        fns[(name, "daqp_weighted")] = _in_turn(dq.solve_weighted, stacked)
    times = _interleaved_medians(fns, reps)
    for row in out_sets:
        for way in ("ours",) + WAYS:
            row[f"{way}_s"] = times[(row["set"], way)]
    return {"installed": True, "version": version, "sets": out_sets}
