"""Timing one point of ``hqp-bench bench --scaling`` (:mod:`hqp_bench.runs.scaling`): a solver
per core and backend, one ``perf_counter`` pair around each solve of the perturbed copies in
turn, and the physical floor of the same run (``mj_step`` of the generated n-DoF chain, the
LAPACK calls of the same factorisations).

A plain point times ``HierarchicalQP.solve`` (its fallback chain: the compiled core, the
reference core for what it does not settle). A transition point times the tick's cascades as
the controller solves them: with the compiled core its tick program
(:class:`~hqp_bench.transition.program_solver.ProgramSolver`, one kernel call), with the
reference core :class:`~hqp_bench.transition.solver.CascadeSolver`.
"""

from __future__ import annotations

import time

import numpy as np

from hqp_bench.kernels.build import CORES
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.runs.scaling_problems import (TRANSITION_BETA, Problem, synthetic_problem,
                                            transition_plan)

BUDGET_S = 0.25  # timing budget per point (s)
MIN_REPS, MAX_REPS = 16, 400
POINT_CAP_S = 5.0  # a point whose solves are this slow gets 3 solves, not MIN_REPS


def available_cores() -> tuple[str, ...]:
    """Every HQP core (:data:`hqp_bench.kernels.build.CORES`): the compiled core and the numpy reference."""
    return tuple(CORES)


def make_hqp(n: int, core: str = "reference", backend: str = "proxsuite") -> HierarchicalQP:
    """A solver with the given core and backend."""
    return HierarchicalQP(n, core=core, backend=backend)

class _Timed:
    """Solves one kind of point and reports (seconds, level solves, backend calls, x, ok).
    Kind ``plain_program``: the plain cascade as the controller solves a tick without a
    transition, through the compiled core's tick program (the like of a transition point)."""

    def __init__(self, hqp: HierarchicalQP, kind: str, names: list[str]) -> None:
        self.hqp = hqp
        self.transition = kind.startswith("transition") or kind == "plain_program"
        self.program = None  # the compiled core's tick programs, kept across the variants
        if self.transition:
            from hqp_bench.transition.specs import blended_spec, plain_spec

            if kind == "plain_program":
                if hqp.compiled is None:
                    raise ValueError("a plain_program point runs the compiled core's tick "
                                     "program")
                spec = plain_spec(names)
                self.roots_of = lambda b: [spec]
                self.spec = spec
            else:
                plan = transition_plan(names)
                self.roots_of = lambda b: [blended_spec(plan, b)]
                self.spec = blended_spec(plan, TRANSITION_BETA)
            if hqp.compiled is not None:
                from hqp_bench.transition.program_solver import ProgramSolver

                self.program = ProgramSolver(hqp, None, lambda name: None)

    def __call__(self, problem: Problem) -> tuple[float, int, int, np.ndarray, bool]:
        hard = problem.hard_level()
        if self.transition:
            return self._transition(problem, hard)
        levels = problem.levels()
        t0 = time.perf_counter()
        sol = self.hqp.solve(levels, hard)
        dt = time.perf_counter() - t0
        return dt, sol.n_qp, sol.n_backend_qp, sol.x, sol.ok

    def _transition(self, problem: Problem, hard) -> tuple[float, int, int, np.ndarray, bool]:
        by_name = problem.task_levels()
        if self.program is not None:
            ps = self.program
            ps.hard, ps.levels = hard, by_name.__getitem__  # this variant's rows (same shapes)
            t0 = time.perf_counter()
            tick = ps.solve(self.roots_of, TRANSITION_BETA)
            dt = time.perf_counter() - t0
            st = tick.states[0]
            return dt, tick.n_qp, tick.n_backend_qp, st.x, bool(st.ok)
        from hqp_bench.transition.solver import CascadeSolver

        levels = by_name.__getitem__
        t0 = time.perf_counter()
        cs = CascadeSolver(self.hqp, hard, lambda e: levels(e.task))
        st = cs.solve(self.spec)
        dt = time.perf_counter() - t0
        return dt, cs.n_qp, cs.n_backend_qp, st.x, bool(st.ok)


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



def _interleaved_medians(fns: dict, reps: int, rounds: int = 20) -> dict:
    """Median seconds per call of each of ``fns`` (name -> callable), ``reps`` calls each,
    timed one by one in ``rounds`` rounds that take every function in turn: a slow stretch of
    a shared host falls on all of them alike."""
    per = max(1, reps // rounds)
    ts = {k: np.empty(per * rounds) for k in fns}
    for fn in fns.values():
        fn()
    for r in range(rounds):
        for k, fn in fns.items():
            t = ts[k]
            for i in range(r * per, (r + 1) * per):
                t0 = time.perf_counter()
                fn()
                t[i] = time.perf_counter() - t0
    return {k: float(np.median(t)) for k, t in ts.items()}


def public_api_times(n: int = 7, levels: int = 3, reps: int = 400) -> dict:
    """The public solver API on the scaling suite's ``n``-DoF, ``levels``-level equality
    hierarchy under its torque-limit rows, median seconds per call over its variants (the
    variants' rows written each call; the calls interleaved, :func:`_interleaved_medians`):
    ``solve`` with Levels built for the call (``solve_fresh_s``), ``solve`` with prebuilt Levels
    (``solve_prebuilt_s``), a :meth:`~hqp_bench.qp.hqp.HierarchicalQP.prepare`'d problem given
    its numbers by ``update`` and solved (``prepared_s``), the same given them by writes into its
    level views (``view.A[:] = A``, ``view.bounds[:] = b``) and solved (``prepared_views_s``;
    both read the answer's ``x``),
    and the kernel call alone on the prepared tables: through the compiled core's ``run``
    (``kernel_call_s``, the header written per call) and with its arguments bound, as the
    controller's tick program calls it (``kernel_bare_s``). ``prepared_vs_kernel`` =
    ``prepared_s / kernel_call_s``, ``views_vs_kernel`` = ``prepared_views_s / kernel_call_s``,
    ``views_vs_bare`` = ``prepared_views_s / kernel_bare_s``. Empty without the compiled
    core."""
    if "compiled" not in available_cores():
        return {}
    problems = synthetic_problem(n, levels, False)
    hqp = HierarchicalQP(n)
    built = [(p.levels(), p.hard_level()) for p in problems]
    prepared = hqp.prepare(*built[0])
    views = [prepared.level(i) for i in range(levels)]
    core = hqp.compiled
    ws = core.workspace
    bare_args = prepared._args  # run_program's arguments, as PreparedProblem.solve binds them
    entry = core.kernel.run_program
    v = [0]

    def fresh():
        p = problems[v[0] % len(problems)]
        v[0] += 1
        return hqp.solve([Level.equality(A, b) for A, b in p.tasks], p.hard_level())

    def prebuilt():
        lv, hard = built[v[0] % len(built)]
        v[0] += 1
        return hqp.solve(lv, hard)

    def prepared_solve():
        p = problems[v[0] % len(problems)]
        v[0] += 1
        for i, (A, b) in enumerate(p.tasks):
            prepared.update(i, A=A, target=b)
        return prepared.solve().x  # (a caller reads the answer)

    def prepared_views():
        p = problems[v[0] % len(problems)]
        v[0] += 1
        for view, (A, b) in zip(views, p.tasks):
            view.A[:] = A
            view.bounds[:] = b
        return prepared.solve().x  # (a caller reads the answer)

    def kernel():
        return core.run(prepared._cascade)

    def bare():
        ws.call(entry, *bare_args)

    out = _interleaved_medians({"solve_fresh_s": fresh, "solve_prebuilt_s": prebuilt,
                                "prepared_s": prepared_solve, "prepared_views_s": prepared_views,
                                "kernel_call_s": kernel, "kernel_bare_s": bare}, reps)
    out["prepared_vs_kernel"] = out["prepared_s"] / out["kernel_call_s"]
    out["views_vs_kernel"] = out["prepared_views_s"] / out["kernel_call_s"]
    out["views_vs_bare"] = out["prepared_views_s"] / out["kernel_bare_s"]
    out.update(n=n, levels=levels)
    return out


class NaiveCascade:
    """The baseline of issue 35 for equality hierarchies: a naive cascade of persistent,
    warm-started proxsuite QPs, one per level. Level k minimises ``||A_k x - b_k||² + ε||x||²``
    subject to ``A_i x = A_i x_i`` for every level i above (the value it reached) and the hard
    rows; one dense QP object per level, initialised on the first solve and then updated and
    solved from its previous answer, at proxsuite's default accuracy (``eps_abs`` 1e-5; at
    1e-9 the same cascade took 230 ms a solve at n = 56, 3 levels, measured). No null space, no
    pinning, no minimum-norm step: what a user would write first with a QP solver."""

    EPS = 1e-9  # the Tikhonov term that makes each level's QP strictly convex

    def __init__(self, n: int, levels: int) -> None:
        import proxsuite

        self._px = proxsuite.proxqp
        self.n = n
        self.qps: list = [None] * levels

    def solve(self, problem: Problem) -> np.ndarray:
        M, lo, hi = problem.hard
        n = self.n
        pinned_A, pinned_b = np.zeros((0, n)), np.zeros(0)
        x = np.zeros(n)
        for k, (A, b) in enumerate(problem.tasks):
            H = A.T @ A + self.EPS * np.eye(n)
            g = -A.T @ b
            qp = self.qps[k]
            if qp is None:
                qp = self._px.dense.QP(n, pinned_A.shape[0], M.shape[0])
                qp.settings.verbose = False
                qp.init(H, g, pinned_A, pinned_b, M, lo, hi)
                qp.solve()
                qp.settings.initial_guess = (
                    self._px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
                self.qps[k] = qp
            else:
                qp.update(H, g, pinned_A, pinned_b, M, lo, hi)
                qp.solve()
            x = np.array(qp.results.x)
            pinned_A = np.vstack([pinned_A, A])
            pinned_b = np.concatenate([pinned_b, A @ x])
        return x


def naive_cascade_point(n: int, levels: int, budget: float = BUDGET_S,
                        min_reps: int = MIN_REPS, max_reps: int = MAX_REPS) -> dict:
    """:class:`NaiveCascade` timed on the equality point (n, levels) as :func:`measure_point`
    times a core (the perturbed copies in turn, one ``perf_counter`` pair a solve), beside
    the compiled core's answer: ``max_residual_vs_compiled``, the largest difference of a
    level's residual norm ``||A_k x - b_k||`` (its x is another point: where the hierarchy
    leaves freedom ε and the solver's tolerance pick it, not a minimum-norm step)."""
    problems = synthetic_problem(n, levels, False)
    naive = NaiveCascade(n, levels)
    times, xs = [], []
    t_end = time.perf_counter() + budget
    while len(times) < max_reps and (len(times) < min_reps or time.perf_counter() < t_end):
        p = problems[len(times) % len(problems)]
        t0 = time.perf_counter()
        x = naive.solve(p)
        times.append(time.perf_counter() - t0)
        if len(xs) < len(problems):
            xs.append(x)
    out = {"n": n, "levels": levels, "tick_mean_s": float(np.mean(times)),
           "tick_p50_s": float(np.median(times)), "reps": len(times)}
    if "compiled" in available_cores():
        hqp = make_hqp(n, "compiled")
        worst = 0.0
        for p, x in zip(problems, xs):
            xc = hqp.solve(p.levels(), p.hard_level()).x
            for A, b in p.tasks:
                worst = max(worst, abs(np.linalg.norm(A @ x - b) - np.linalg.norm(A @ xc - b)))
        out["max_residual_vs_compiled"] = float(worst)
    return out
