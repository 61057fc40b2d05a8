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
  swap of task levels 2 and 3 at β = 0.5 (:class:`~hqp_bench.transition.solver.CascadeSolver` on the
  blended spec: the blended cascade and the cascades its entries are offset by).

Every point is timed for every QP backend and every core the installed
:class:`~hqp_bench.qp.hqp.HierarchicalQP` offers (:func:`available_cores`), on ``VARIANTS``
perturbed copies (consecutive "ticks") solved in turn; each solve is one ``perf_counter`` pair
around ``HierarchicalQP.solve`` (or ``CascadeSolver.solve``). Reported per point: mean, p99, QP
(level) solves and backend calls per solve, and the largest answer difference to the first
core/backend. The physical floor is measured in the same run: ``mj_step`` of the generated
n-DoF chain (:mod:`hqp_bench.model.chain`) and the LAPACK calls of the same factorisations
(:func:`lapack_floor`). Exponents of time in n and in L are fitted by log-log least squares.

Figures only: no test asserts a time.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hqp_bench.kernels.build import CORES
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.io.jsonout import dumps
from hqp_bench.qp.backends import backend_names

SIZES = (7, 14, 28, 56)
LEVEL_COUNTS = (1, 2, 3, 5, 8, 12)
ROWS = 6  # rows per task level
BACKENDS = tuple(backend_names())  # every registered QP backend
TRANSITION_N = 7
TRANSITION_BETA = 0.5
VARIANTS = 8  # perturbed copies of a hierarchy, solved in turn (consecutive ticks)
BUDGET_S = 0.25  # timing budget per point (s)
MIN_REPS, MAX_REPS = 16, 400
POINT_CAP_S = 5.0  # a point whose solves are this slow gets 3 solves, not MIN_REPS
SEED = 18


# ------------------------------------------------------------------------------ cores


def available_cores() -> tuple[str, ...]:
    """Every HQP core (:data:`hqp_bench.kernels.build.CORES`): the compiled core and the numpy reference."""
    return tuple(CORES)


def make_hqp(n: int, core: str = "reference", backend: str = "proxsuite") -> HierarchicalQP:
    """A solver with the given core and backend."""
    return HierarchicalQP(n, core=core, backend=backend)


# ------------------------------------------------------------------------------ problems


@dataclass
class Problem:
    """One synthetic hierarchy: task levels (top first), the optional inequality level on top,
    torque-limit-like hard rows. Arrays only; :meth:`levels` builds the Level objects."""

    n: int
    tasks: list[tuple[np.ndarray, np.ndarray]]  # (A 6×n, b 6)
    limit: tuple[np.ndarray, np.ndarray] | None  # (A 2n×n, upper 2n), lower = -inf
    hard: tuple[np.ndarray, np.ndarray, np.ndarray]  # (M, lower, upper)

    def task_levels(self) -> dict[str, Level]:
        out = {}
        if self.limit is not None:
            A, up = self.limit
            out["limits"] = Level(A, np.full(A.shape[0], -np.inf), up, "limits")
        for i, (A, b) in enumerate(self.tasks):
            out[f"T{i + 1}"] = Level.equality(A, b, f"T{i + 1}")
        return out

    def levels(self) -> list[Level]:
        return list(self.task_levels().values())

    def hard_level(self) -> Level:
        M, lo, hi = self.hard
        return Level(M, lo, hi, "torque_limits")

    def names(self) -> list[str]:
        return (["limits"] if self.limit is not None else []) + [
            f"T{i + 1}" for i in range(len(self.tasks))]


def _jacobian_like(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """An m×n matrix with singular values from 1 down to 0.03 (a task Jacobian's spread)."""
    k = min(m, n)
    U, _ = np.linalg.qr(rng.standard_normal((m, k)))
    V, _ = np.linalg.qr(rng.standard_normal((n, k)))
    return (U * np.logspace(0.0, -1.5, k)) @ V.T


def _inertia_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """An SPD n×n matrix with eigenvalues from 5 down to 0.05 (kg m², armature included)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.logspace(np.log10(5.0), np.log10(0.05), n)) @ Q.T


def synthetic_problem(n: int, levels: int, inequality: bool, seed: int = SEED,
                      variants: int = VARIANTS) -> list[Problem]:
    """``variants`` perturbed copies (consecutive "ticks") of one seeded hierarchy."""
    rng = np.random.default_rng([seed, n, levels, int(inequality)])
    tasks = [(_jacobian_like(rng, ROWS, n), 5.0 * rng.standard_normal(ROWS))
             for _ in range(levels)]
    M = _inertia_like(rng, n)
    h = 10.0 * rng.standard_normal(n)
    dirs = [(rng.standard_normal((ROWS, n)), rng.standard_normal(ROWS)) for _ in range(levels)]
    # the joint-limit-like level: bounds from the equality stack's own answer, a few cutting it
    x_eq = HierarchicalQP(n).solve([Level.equality(A, b) for A, b in tasks]).x
    cut = rng.choice(n, size=max(1, n // 7), replace=False)
    up = np.abs(x_eq) + 1.0 + rng.uniform(0.0, 2.0, n)
    lo = -(np.abs(x_eq) + 1.0 + rng.uniform(0.0, 2.0, n))
    side = rng.integers(0, 2, cut.size)
    up[cut[side == 0]] = x_eq[cut[side == 0]] - 0.5
    lo[cut[side == 1]] = x_eq[cut[side == 1]] + 0.5
    lo, up = np.minimum(lo, up - 0.1), np.maximum(up, lo + 0.1)
    limit = (np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([up, -lo])) if inequality else None

    def perturbed(v: int) -> list[tuple[np.ndarray, np.ndarray]]:
        eps = 0.002 * v  # a small drift per tick, like a moving robot
        return [(A + eps * dA / math.sqrt(n), b + eps * db) for (A, b), (dA, db) in zip(tasks, dirs)]

    # torque limits with margin at every level's point of the cascade, with and without the
    # limit level, in the old and the swapped order, first and last variant: inactive all
    # along, as on most ticks of the controller (the cascade checks them and moves on; they
    # bind in a QP only when a task demands too much)
    tau_abs = np.zeros(n)
    for v in (0, variants - 1):
        eq_levels = [Level.equality(A, b) for A, b in perturbed(v)]
        stacks = [eq_levels]
        if levels >= 3:  # the transition tick's new stack (task levels 2 and 3 swapped)
            stacks.append([eq_levels[0], eq_levels[2], eq_levels[1]] + eq_levels[3:])
        if limit is not None:
            top = [Level(limit[0], np.full(2 * n, -np.inf), limit[1])]
            stacks += [top + st for st in stacks]
        for stack in stacks:
            solver = HierarchicalQP(n)
            for k in range(1, len(stack) + 1):
                tau_abs = np.maximum(tau_abs, np.abs(M @ solver.solve(stack[:k]).x + h))
    tau_max = 1.5 * tau_abs + 20.0
    out = [Problem(n, perturbed(v), limit, (M, -tau_max - h, tau_max - h)) for v in range(variants)]
    return out


# ------------------------------------------------------------------------------ one solve


def transition_spec(names: list[str]):
    """The blended cascade spec of a swap of task levels 2 and 3 at β = 0.5 (eq. 17)."""
    from hqp_bench.transition.plans import TransitionPlan
    from hqp_bench.transition.specs import blended_spec

    top = 1 if names[0] == "limits" else 0  # the inequality level stays on top
    new = list(names)
    new[top + 1], new[top + 2] = new[top + 2], new[top + 1]
    plan = TransitionPlan.build(names, new)
    return blended_spec(plan, TRANSITION_BETA)


class _Timed:
    """Solves one kind of point and reports (seconds, level solves, backend calls, x)."""

    def __init__(self, hqp: HierarchicalQP, kind: str, names: list[str]) -> None:
        self.hqp = hqp
        self.transition = kind.startswith("transition")
        self.spec = transition_spec(names) if self.transition else None

    def __call__(self, problem: Problem) -> tuple[float, int, int, np.ndarray, bool]:
        hard = problem.hard_level()
        if self.transition:
            from hqp_bench.transition.solver import CascadeSolver

            by_name = problem.task_levels()
            levels = by_name.__getitem__
            t0 = time.perf_counter()
            cs = CascadeSolver(self.hqp, hard, lambda e: levels(e.task))
            st = cs.solve(self.spec)
            dt = time.perf_counter() - t0
            return dt, cs.n_qp, cs.n_backend_qp, st.x, bool(st.ok)
        levels = problem.levels()
        t0 = time.perf_counter()
        sol = self.hqp.solve(levels, hard)
        dt = time.perf_counter() - t0
        return dt, sol.n_qp, sol.n_backend_qp, sol.x, sol.ok


def solve_once(problem: Problem, kind: str, core: str = "reference",
               backend: str = "proxsuite") -> np.ndarray:
    """The answer of one problem of one kind with a fresh solver (for tests)."""
    return _Timed(make_hqp(problem.n, core, backend), kind, problem.names())(problem)[3]


def measure_point(problems: list[Problem], kind: str, core: str, backend: str,
                  budget: float = BUDGET_S, min_reps: int = MIN_REPS,
                  max_reps: int = MAX_REPS) -> dict:
    """Time one (n, L, kind) point: the variants in turn, within ``budget`` seconds."""
    n = problems[0].n
    solver = _Timed(make_hqp(n, core, backend), kind, problems[0].names())
    for p in problems[:1]:  # warm-up (first QP objects, caches)
        solver(p)
    times, qps, backs = [], [], []
    x0 = None
    ok = True
    start = time.perf_counter()
    cpu0 = time.process_time()
    i = 0
    while i < max_reps:
        el = time.perf_counter() - start
        # at least min_reps solves, unless one point would take more than POINT_CAP_S (then 3)
        if not (el < budget or (i < min_reps and el < POINT_CAP_S) or i < 3):
            break
        dt, nq, nb, x, good = solver(problems[i % len(problems)])
        ok &= good
        if i == 0:
            x0 = x.copy()
        times.append(dt)
        qps.append(nq)
        backs.append(nb)
        i += 1
    cpu = (time.process_time() - cpu0) / i
    t = np.array(times)
    return {"tick_mean_s": float(t.mean()), "tick_p99_s": float(np.percentile(t, 99)),
            "tick_p50_s": float(np.median(t)), "cpu_mean_s": float(cpu), "reps": int(t.size),
            "qp_per_solve": float(np.mean(qps)), "backend_qp_per_solve": float(np.mean(backs)),
            "ok": bool(ok), "_x0": x0}


# ------------------------------------------------------------------------------ the floor


def lapack_floor(problem: Problem, reps: int = 200) -> float:
    """Median seconds for the LAPACK/BLAS work of the same cascade, called directly: for every task
    level that enters with freedom left, the product ``A Z``, its factorisation (pivoted QR
    ``dgeqp3`` + ``dorgqr`` for at most 7 rows and columns, divide-and-conquer SVD ``dgesdd``
    otherwise, as :class:`HierarchicalQP` chooses) and the null-space update ``Z N``. The
    inequality level's active-set work has no comparable closed form and is not included."""
    from scipy.linalg.lapack import dgeqp3, dgesdd, dorgqr

    n = problem.n
    As = [A for A, _ in problem.tasks]

    def cascade() -> None:
        Z = np.eye(n)
        for A in As:
            p = Z.shape[1]
            if p == 0:
                break
            B = A @ Z
            m = B.shape[0]
            if max(m, p) <= 7 and m <= p:
                qr, jpvt, tau, _, _ = dgeqp3(B.T)
                a = np.zeros((p, p), order="F")
                a[:, :m] = qr
                Q, _, _ = dorgqr(a, tau)
                null = Q[:, m:]
            else:
                u, s, vt, _ = dgesdd(B, compute_uv=1, full_matrices=1)
                r = int((s > 1e-9 * max(1.0, s[0])).sum())
                null = vt[r:].T
            Z = Z @ null

    cascade()
    return _median_time(cascade, reps)


def mujoco_step_time(n: int, steps: int = 400) -> float:
    """Median seconds per ``mj_step`` of the generated n-DoF chain at its ready pose (torque =
    gravity, clipped to the limits)."""
    import mujoco

    from hqp_bench.model.chain import load_chain

    m = load_chain(n)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    d.ctrl[:] = np.clip(d.qfrc_bias, m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
    for _ in range(20):
        mujoco.mj_step(m, d)
    return _median_time(lambda: mujoco.mj_step(m, d), steps)


def _median_time(fn, reps: int) -> float:
    """Median seconds of ``reps`` calls (robust to a shared machine's preemptions)."""
    ts = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts))


# ------------------------------------------------------------------------------ fits


def _slope(xs, ys) -> float:
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return float(np.polyfit(lx, ly, 1)[0])


def _joint_fit(pts: list[dict], stat: str = "tick_mean_s") -> tuple[float, float]:
    """log t = a + p log n + q log L by least squares; returns (p, q)."""
    X = np.column_stack([np.ones(len(pts)), [math.log(p["n"]) for p in pts],
                         [math.log(p["levels"]) for p in pts]])
    y = np.log([p[stat] for p in pts])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(coef[1]), float(coef[2])


def fits(points: list[dict], n_min: int = 14) -> dict:
    """Exponents per series (core, backend, kind): ``exponent_n`` from the joint fit over the
    points with n >= ``n_min`` (every L), ``exponent_levels`` from the joint fit over every
    point; ranges = the per-L slopes in n and the per-n slopes in L."""
    series: dict[tuple, list[dict]] = {}
    for p in points:
        if p["kind"] in ("equality", "inequality"):
            series.setdefault((p["core"], p["backend"], p["kind"]), []).append(p)
    out = []
    for (core, backend, kind), pts in series.items():
        big = [p for p in pts if p["n"] >= n_min]
        ns = sorted({p["n"] for p in big})
        Ls = sorted({p["levels"] for p in pts})
        if len(ns) < 2 or len(Ls) < 2:
            continue
        e_n, _ = _joint_fit(big)
        _, e_l = _joint_fit(pts)
        per_L = [_slope([p["n"] for p in big if p["levels"] == L],
                        [p["tick_mean_s"] for p in big if p["levels"] == L]) for L in Ls]
        per_n = [_slope([p["levels"] for p in pts if p["n"] == n],
                        [p["tick_mean_s"] for p in pts if p["n"] == n])
                 for n in sorted({p["n"] for p in pts})]
        fit = {"core": core, "backend": backend, "kind": kind, "exponent_n": e_n,
               "exponent_n_range": [min(per_L), max(per_L)], "exponent_levels": e_l,
               "exponent_levels_range": [min(per_n), max(per_n)], "n_min": n_min}
        if all("tick_p50_s" in p for p in pts):  # the median is robust to a busy machine
            fit["exponent_n_p50"] = _joint_fit(big, "tick_p50_s")[0]
            fit["exponent_levels_p50"] = _joint_fit(pts, "tick_p50_s")[1]
        out.append(fit)
    return out


# ------------------------------------------------------------------------------ the run


def headline_core(cores: tuple[str, ...]) -> str:
    return "compiled" if "compiled" in cores else cores[0]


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
    return {"scaling": points, "fit": fit, "floor": floors, "cores": list(cores),
            "backends": list(backends), "machine": machine_facts(),
            "setup": {"rows_per_level": ROWS, "variants": VARIANTS, "budget_s": budget,
                      "min_reps": min_reps, "max_reps": max_reps, "seed": SEED,
                      "transition_beta": TRANSITION_BETA}}


def _find(result: dict, **kw) -> dict | None:
    for p in result["scaling"]:
        if all(p[k] == v for k, v in kw.items()):
            return p
    return None


def targets(result: dict) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) of the issue's solver targets, from this run."""
    head = result["fit"]["core"]
    be = result["fit"]["backend"]
    out = []
    f = result["fit"]
    if "exponent_n" in f:
        r = f["exponent_n_range"]
        out.append(("exponent in n <= 3.2 (n >= 14)",
                    f"{f['exponent_n']:.2f} (per L {r[0]:.2f}..{r[1]:.2f})",
                    "met" if f["exponent_n"] <= 3.2 else "missed"))
        r = f["exponent_levels_range"]
        out.append(("exponent in L <= 1.2", f"{f['exponent_levels']:.2f} (per n {r[0]:.2f}..{r[1]:.2f})",
                    "met" if f["exponent_levels"] <= 1.2 else "missed"))
    p = _find(result, n=28, levels=5, kind="equality", core=head, backend=be)
    if p:
        label = "n = 28, 5 levels <= 0.5 ms" + ("" if head == "compiled" else f" ({head} core)")
        out.append((label, f"{p['tick_mean_s'] * 1e3:.3f} ms (p50 {p['tick_p50_s'] * 1e3:.3f})",
                    "met" if p["tick_mean_s"] <= 0.5e-3 else "missed"))
    p = _find(result, n=7, levels=12, kind="equality", core=head, backend=be)
    if p:
        out.append(("n = 7, 12 levels <= 0.1 ms",
                    f"{p['tick_mean_s'] * 1e3:.3f} ms (p50 {p['tick_p50_s'] * 1e3:.3f})",
                    "met" if p["tick_mean_s"] <= 0.1e-3 else "missed"))
    a = _find(result, n=7, levels=3, kind="transition", core=head, backend=be)
    b = _find(result, n=7, levels=3, kind="equality", core=head, backend=be)
    if a and b:
        ratio = a["tick_mean_s"] / b["tick_mean_s"]
        r50 = a["tick_p50_s"] / b["tick_p50_s"]
        out.append(("transition tick (n = 7, 3 levels) <= 1.5x plain",
                    f"{ratio:.2f}x ({a['tick_mean_s'] * 1e6:.0f} / {b['tick_mean_s'] * 1e6:.0f} µs;"
                    f" p50 {r50:.2f}x)",
                    "met" if ratio <= 1.5 else "missed"))
    return out


def table(result: dict) -> str:
    """The points, the floors, the fits and the targets as text."""
    fl = result["floor"]
    head = ("n", "L", "kind", "core", "backend", "mean µs", "p50 µs", "p99 µs", "CPU µs",
            "QP/solve", "backend",
            "reps", "max|Δx|", "LAPACK µs", "mj_step µs")
    lines = [" | ".join(head), "-" * 110]
    for p in result["scaling"]:
        lap = fl["lapack_s"].get(f"{p['n']}x{p['levels']}")
        lines.append(" | ".join([
            str(p["n"]), str(p["levels"]), p["kind"], p["core"], p["backend"],
            f"{p['tick_mean_s'] * 1e6:.1f}", f"{p['tick_p50_s'] * 1e6:.1f}",
            f"{p['tick_p99_s'] * 1e6:.1f}", f"{p['cpu_mean_s'] * 1e6:.1f}",
            f"{p['qp_per_solve']:.2f}", f"{p['backend_qp_per_solve']:.2f}", str(p["reps"]),
            f"{p['max_dx_vs_first']:.1e}" + ("" if p["ok"] else " FAILED"),
            f"{lap * 1e6:.1f}" if lap is not None else "",
            f"{fl['mujoco_step_s'][str(p['n'])] * 1e6:.1f}"]))
    lines.append("")
    lines.append("fitted exponents (log-log least squares; n from the points with n >= 14):")
    if not result["fit"]["series"]:
        ns = sorted({p["n"] for p in result["scaling"]})
        Ls = sorted({p["levels"] for p in result["scaling"]})
        lines.append(f"  none: a fit needs two sizes n >= 14 and two level counts (this run: n "
                     f"{', '.join(map(str, ns)) or '-'}; L {', '.join(map(str, Ls)) or '-'})")
    for s in result["fit"]["series"]:
        lines.append(f"  {s['core']:10s} {s['backend']:10s} {s['kind']:11s} "
                     f"time ~ n^{s['exponent_n']:.2f} (per L {s['exponent_n_range'][0]:.2f}.."
                     f"{s['exponent_n_range'][1]:.2f}) · L^{s['exponent_levels']:.2f} "
                     f"(per n {s['exponent_levels_range'][0]:.2f}.."
                     f"{s['exponent_levels_range'][1]:.2f})"
                     + (f"; medians: n^{s['exponent_n_p50']:.2f} · L^{s['exponent_levels_p50']:.2f}"
                        if "exponent_n_p50" in s else ""))
    lines.append("")
    lines.append("targets (this run):")
    met = targets(result)
    if not met:
        lines.append("  none measured: their points (the fits; n = 28 with 5 levels; n = 7 with 3 "
                     "and 12 levels) are not in this run")
    for t, m, v in met:
        lines.append(f"  {t}: {m} -> {v}")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, numpy "
                 f"{m['numpy']}, mujoco {m['mujoco']}; cores timed: {', '.join(result['cores'])}")
    return "\n".join(lines)


def plot(result: dict, path: str | Path) -> Path:
    """Log-log figure: time vs n per L and time vs L per n (headline core, first backend),
    with the O(L·n³) reference and the floors (MuJoCo step, LAPACK) of the same run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    head, be = result["fit"]["core"], result["fit"]["backend"]
    pts = [p for p in result["scaling"] if p["core"] == head and p["backend"] == be]
    eq = [p for p in pts if p["kind"] == "equality"]
    iq = [p for p in pts if p["kind"] == "inequality"]
    ns = sorted({p["n"] for p in eq})
    Ls = sorted({p["levels"] for p in eq})
    fl = result["floor"]
    # reference c·L·n³ through the geometric mean of the equality points with n >= 14
    big = [p for p in eq if p["n"] >= 14] or eq
    c = math.exp(np.mean([math.log(p["tick_mean_s"] / (p["levels"] * p["n"] ** 3)) for p in big]))
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    cmap = plt.get_cmap("viridis")
    for i, L in enumerate(Ls):
        col = cmap(i / max(1, len(Ls) - 1))
        sel = sorted((p for p in eq if p["levels"] == L), key=lambda p: p["n"])
        ax[0].plot([p["n"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "o-", color=col,
                   label=f"L={L}")
        sel = sorted((p for p in iq if p["levels"] == L), key=lambda p: p["n"])
        ax[0].plot([p["n"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "x--", color=col,
                   alpha=0.6)
        ax[0].plot(ns, [fl["lapack_s"][f"{n}x{L}"] * 1e3 for n in ns], ":", color=col, alpha=0.8)
    nn = np.array(ns, float)
    for L in (Ls[0], Ls[-1]):
        ax[0].plot(nn, c * L * nn ** 3 * 1e3, "-", color="0.6", lw=3, alpha=0.4)
    ax[0].plot(ns, [fl["mujoco_step_s"][str(n)] * 1e3 for n in ns], "k-.", label="mj_step")
    ax[0].plot([], [], ":", color="0.3", label="LAPACK floor")
    ax[0].plot([], [], "x--", color="0.3", label="+ inequality level")
    ax[0].plot([], [], "-", color="0.6", lw=3, alpha=0.4, label=f"c·L·n³ (L={Ls[0]}, {Ls[-1]})")
    ax[0].set(xscale="log", yscale="log", xlabel="n (variables)", ylabel="solve time (ms)",
              title=f"time vs n per L ({head} core, {be})")
    ax[0].set_xticks(ns, [str(n) for n in ns])
    ax[0].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[0].legend(fontsize=7, ncol=2)
    LL = np.array(Ls, float)
    for i, n in enumerate(ns):
        col = plt.get_cmap("plasma")(i / max(1, len(ns) - 1) * 0.85)
        sel = sorted((p for p in eq if p["n"] == n), key=lambda p: p["levels"])
        ax[1].plot([p["levels"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "o-",
                   color=col, label=f"n={n}")
        sel = sorted((p for p in iq if p["n"] == n), key=lambda p: p["levels"])
        ax[1].plot([p["levels"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "x--",
                   color=col, alpha=0.6)
        ax[1].plot(Ls, [fl["lapack_s"][f"{n}x{L}"] * 1e3 for L in Ls], ":", color=col, alpha=0.8)
        ax[1].plot(LL, c * LL * n ** 3 * 1e3, "-", color=col, lw=3, alpha=0.2)
        ax[1].axhline(fl["mujoco_step_s"][str(n)] * 1e3, color=col, ls="-.", lw=0.8)
    ax[1].plot([], [], "-", color="0.5", lw=3, alpha=0.3, label="c·L·n³")
    ax[1].plot([], [], ":", color="0.3", label="LAPACK floor")
    ax[1].plot([], [], "-.", color="0.3", lw=0.8, label="mj_step")
    ax[1].set(xscale="log", yscale="log", xlabel="L (task levels of 6 rows)",
              ylabel="solve time (ms)", title="time vs L per n")
    ax[1].set_xticks(Ls, [str(L) for L in Ls])
    ax[1].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
