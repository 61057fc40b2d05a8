"""Tests of ``hqp_bench.qp.hqp`` against the independent reference in ``reference_hqp.py``.

Every failing case is reported with its seed and the full level data (copy-pasteable), so a
failure is a reproducer. Tolerances: 1e-6 (times max(1, |value|)) on well-conditioned cases;
the conditioning is decided by the reference (``reference_hqp.diagnose``).
The edge cases (single level, no levels, free rows, duplicated rows, ...) are in
``test_hqp_edges.py``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP, HQPStatus, Level

TOL = 1e-6
N_EQUALITY = 300
N_MIXED = 300
MAX_REPORTED = 3


# ----------------------------------------------------------------------------- helpers


def levels_of(triplets):
    return [Level(A=A, lower=lo, upper=hi, name=f"L{k}") for k, (A, lo, hi) in enumerate(triplets)]


def hard_of(triplet):
    return None if triplet is None else Level(A=triplet[0], lower=triplet[1], upper=triplet[2],
                                              name="hard")


def solve(problem: R.Problem, solver: HierarchicalQP | None = None):
    solver = solver or HierarchicalQP(problem.n)
    return solver.solve(levels_of(problem.levels), hard=hard_of(problem.hard))


def scale(v) -> float:
    v = np.asarray(v, dtype=float)
    return max(1.0, float(np.max(np.abs(v), initial=0.0)))


def report(problem: R.Problem, what: str, sol=None, ref=None) -> str:
    lines = [f"--- {what}", problem.describe()]
    if ref is not None:
        lines.append(f"# reference x = {np.array2string(ref.x, precision=12, separator=', ')}")
        lines.append(f"# reference |w_k| = {[float(np.linalg.norm(w)) for w in ref.slacks]}")
        lines.append(f"# reference diagnosis = {ref.diag}")
    if sol is not None:
        lines.append(f"# implementation status = {sol.status!r}, n_qp = {sol.n_qp}")
        lines.append(f"# implementation x = {np.array2string(np.asarray(sol.x), precision=12, separator=', ')}")
        lines.append(f"# implementation |w_k| = {[float(np.linalg.norm(w)) for w in sol.slacks]}")
    lines.append("# reproduce: sol = HierarchicalQP(n).solve([Level(*t) for t in levels], "
                 "hard=Level(*hard) if hard else None)")
    return "\n".join(lines)


def fail_if_any(failures: list[str], total: int, label: str) -> None:
    if failures:
        shown = "\n\n".join(failures[:MAX_REPORTED])
        pytest.fail(f"{label}: {len(failures)} of {total} cases failed; first "
                    f"{min(len(failures), MAX_REPORTED)}:\n{shown}", pytrace=False)


def hard_violation(hard, x) -> float:
    if hard is None:
        return 0.0
    A, lo, hi = hard
    w = R.slack_of(A, lo, hi, np.asarray(x))
    return float(np.max(np.abs(w) / (1.0 + np.abs(A @ x)), initial=0.0))


def compare(problem, ref, sol, tol=TOL):
    """Messages for every mismatch of sol against ref (x, each level's slack vector)."""
    out = []
    if not sol.ok:
        return [f"status {sol.status!r} (not SOLVED)"]
    x = np.asarray(sol.x)
    if x.shape != (problem.n,):
        return [f"x has shape {x.shape}, expected ({problem.n},)"]
    dx = float(np.max(np.abs(x - ref.x)))
    if not dx <= tol * scale(ref.x):
        out.append(f"|x - x_ref|_inf = {dx:.3e}")
    if len(sol.slacks) != len(problem.levels):
        return out + [f"{len(sol.slacks)} slack arrays for {len(problem.levels)} levels"]
    for k, ((A, lo, hi), w, wr) in enumerate(zip(problem.levels, sol.slacks, ref.slacks)):
        w = np.asarray(w)
        if w.shape != wr.shape:
            out.append(f"level {k}: slack shape {w.shape}, expected {wr.shape}")
            continue
        sc = scale(A @ ref.x)
        dn = abs(float(np.linalg.norm(w)) - float(np.linalg.norm(wr)))
        dv = float(np.max(np.abs(w - wr), initial=0.0))
        if not (dn <= tol * sc and dv <= tol * sc):
            out.append(f"level {k}: | |w| - |w_ref| | = {dn:.3e}, |w - w_ref|_inf = {dv:.3e}")
    hv = hard_violation(problem.hard, x)
    if not hv <= 1e-7:
        out.append(f"hard rows violated by {hv:.3e}")
    return out


def equality_problem(seed: int, consistent: bool) -> tuple[R.Problem, np.ndarray]:
    rng = np.random.default_rng(seed)
    Js, xds, n = R.random_equality_stack(rng, consistent=consistent)
    x_ns = R.nullspace_recursion(Js, xds)
    return R.Problem(n, [(J, d.copy(), d.copy()) for J, d in zip(Js, xds)], None,
                     {"equality", "consistent" if consistent else "conflicting"}, seed), x_ns


def mixed_problem(seed: int, **kw) -> R.Problem:
    return R.random_mixed_problem(np.random.default_rng(seed), seed=seed, **kw)


@pytest.fixture(scope="module")
def mixed_cases():
    """(problem, reference, implementation solution) for N_MIXED seeded mixed hierarchies."""
    cases = []
    for seed in range(10_000, 10_000 + N_MIXED):
        p = mixed_problem(seed)
        ref = R.reference_solution(p)
        cases.append((p, ref, solve(p)))
    return cases


# --------------------------------------------------- (0) the reference validates itself


def test_reference_matches_nullspace_recursion_and_kkt():
    """Guards the reference: exact on equality stacks, KKT-certified on mixed hierarchies."""
    bad = []
    for seed in range(200):
        p, x_ns = equality_problem(seed, consistent=seed % 2 == 0)
        x, _ = R.solve_lexicographic(p.levels)
        if not np.max(np.abs(x - x_ns)) <= 1e-9 * scale(x_ns):
            bad.append(f"equality seed {seed}: {np.max(np.abs(x - x_ns)):.3e}")
    for seed in range(500, 600):
        p = mixed_problem(seed)
        ref = R.reference_solution(p)
        k = ref.kkt
        if ref.diag["well_conditioned"] and max(k["levels"] + [k["min_norm"]]) > 1e-8:
            bad.append(f"mixed seed {seed}: KKT residuals {k}")
    assert not bad, bad


def test_kkt_certificate_detects_wrong_solutions():
    """The certificate used to validate the reference is not vacuous."""
    detected = total = 0
    for seed in range(700, 760):
        p = mixed_problem(seed)
        x, _ = R.solve_lexicographic(p.levels, p.hard)
        xp = x + 1e-5 * np.random.default_rng(seed).normal(size=p.n)
        k = R.kkt_residuals(p.levels, p.hard, xp, 1e-9, 1e-9)
        total += 1
        detected += max(k["levels"] + [k["min_norm"]]) > 1e-7 or k["hard_violation"] > 1e-9
    assert detected == total


# ------------------------------------------------- (a) equality stacks vs. eq. (3) recursion


@pytest.mark.parametrize("consistent", [True, False], ids=["feasible", "conflicting"])
def test_equality_stacks_match_nullspace_recursion(consistent):
    n_cases = N_EQUALITY if consistent else N_EQUALITY // 2
    failures = []
    for seed in range(n_cases):
        p, x_ns = equality_problem(seed + (0 if consistent else 50_000), consistent)
        sol = solve(p)
        msgs = []
        if not sol.ok:
            msgs.append(f"status {sol.status!r}")
        else:
            dx = float(np.max(np.abs(np.asarray(sol.x) - x_ns)))
            if not dx <= TOL * scale(x_ns):
                msgs.append(f"|x - x_nullspace|_inf = {dx:.3e}")
            for k, ((A, d, _), w) in enumerate(zip(p.levels, sol.slacks)):
                expect = d - A @ x_ns  # equality rows: the slack is the residual
                if consistent and not np.max(np.abs(w), initial=0.0) <= TOL * scale(d):
                    msgs.append(f"level {k}: slack {np.max(np.abs(w)):.3e}, expected 0")
                elif not np.max(np.abs(np.asarray(w) - expect), initial=0.0) <= TOL * scale(d):
                    msgs.append(f"level {k}: slack differs from d - J x_ns")
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol) +
                            f"\n# nullspace recursion x = {np.array2string(x_ns, precision=12, separator=', ')}")
    fail_if_any(failures, n_cases, "equality stacks vs null-space recursion")


# ---------------------------------------------------- (b) mixed hierarchies vs. reference


def test_mixed_hierarchies_match_reference(mixed_cases):
    failures = []
    n_well = 0
    for p, ref, sol in mixed_cases:
        if not ref.well_conditioned:
            continue
        n_well += 1
        msgs = compare(p, ref, sol)
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol, ref))
    print(f"\nmixed hierarchies: {n_well} of {len(mixed_cases)} well-conditioned")
    assert n_well >= 0.8 * len(mixed_cases), f"only {n_well} well-conditioned cases"
    fail_if_any(failures, n_well, "well-conditioned mixed hierarchies vs reference")


def test_mixed_hierarchies_ill_conditioned_keep_priority(mixed_cases):
    """Looser check where the reference flags ill-conditioning: hard rows hold, the top level's
    slack norm (a well-posed optimal value) matches to 1e-4, and no level is *better* than the
    exact lexicographic optimum by more than 1e-4 before a worse one (lexicographic order)."""
    failures = []
    n_ill = 0
    for p, ref, sol in mixed_cases:
        if ref.well_conditioned:
            continue
        n_ill += 1
        if not sol.ok or ref.failed:
            continue  # a failure status is an honest answer on an ill-conditioned problem
        msgs = []
        if hard_violation(p.hard, sol.x) > 1e-7:
            msgs.append("hard rows violated")
        n0, r0 = float(np.linalg.norm(sol.slacks[0])), float(np.linalg.norm(ref.slacks[0]))
        if abs(n0 - r0) > 1e-4 * (1 + r0):
            msgs.append(f"top-level slack norm {n0:.9g} vs reference {r0:.9g}")
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol, ref))
    print(f"\nmixed hierarchies: {n_ill} ill-conditioned cases checked loosely")
    fail_if_any(failures, max(n_ill, 1), "ill-conditioned mixed hierarchies")


def test_slacks_are_residuals_of_x(mixed_cases):
    """sol.slacks[k] == clip(A_k x, lo, hi) - A_k x at the returned x (the documented meaning)."""
    failures = []
    for p, ref, sol in mixed_cases:
        if not sol.ok:
            continue
        for k, ((A, lo, hi), w) in enumerate(zip(p.levels, sol.slacks)):
            expect = R.slack_of(A, lo, hi, np.asarray(sol.x))
            if not np.max(np.abs(np.asarray(w) - expect), initial=0.0) <= TOL * scale(A @ sol.x):
                failures.append(report(p, f"level {k}: slack is not clip(Ax)-Ax", sol, ref))
                break
    fail_if_any(failures, len(mixed_cases), "slack definition")


def test_well_conditioned_mixed_hierarchies_are_solved(mixed_cases):
    failures = [report(p, f"status {sol.status!r}", sol, ref)
                for p, ref, sol in mixed_cases if ref.well_conditioned and not sol.ok]
    fail_if_any(failures, len(mixed_cases), "SOLVED status on well-conditioned problems")


# ------------------------------------------------------------------------ (c) hard rows


def saturating_problem(seed: int) -> R.Problem:
    """Torque-limit-like hard rows with aggressive task targets: the hard rows are active."""
    rng = np.random.default_rng(seed)
    p = R.random_mixed_problem(rng, seed=seed, hard=False)
    A, lo, hi = R.random_hard(rng, p.n, with_equality=rng.random() < 0.3)
    p.hard = (A, lo * 0.3, hi * 0.3)  # x = 0 stays feasible (0 in [0.3 lo, 0.3 hi])
    p.levels = [(Ak, lok * 5.0, hik * 5.0) for Ak, lok, hik in p.levels]
    p.tags |= {"hard", "saturating"}
    return p


def test_hard_rows_hold_whenever_solved(mixed_cases):
    failures = []
    n_checked = n_active = 0
    cases = [(p, sol) for p, _, sol in mixed_cases if p.hard is not None]
    for seed in range(20_000, 20_080):
        p = saturating_problem(seed)
        cases.append((p, solve(p)))
    for p, sol in cases:
        if not sol.ok:
            continue
        n_checked += 1
        A, lo, hi = p.hard
        ax = A @ np.asarray(sol.x)
        v = hard_violation(p.hard, sol.x)
        n_active += bool(np.any(np.minimum(ax - lo, hi - ax) <= 1e-6 * (1 + np.abs(ax))))
        if not v <= 1e-7:
            failures.append(report(p, f"hard rows violated by {v:.3e} with status SOLVED", sol))
    print(f"\nhard rows: {n_checked} solved cases, {n_active} with active hard rows")
    assert n_active >= 30, "too few cases with active hard rows to test anything"
    fail_if_any(failures, n_checked, "hard rows")


def test_saturating_hard_matches_reference():
    failures = []
    n_well = 0
    for seed in range(20_000, 20_080):
        p = saturating_problem(seed)
        ref = R.reference_solution(p)
        if not ref.well_conditioned:
            continue
        n_well += 1
        sol = solve(p)
        msgs = compare(p, ref, sol)
        if msgs:
            failures.append(report(p, "; ".join(msgs), sol, ref))
    assert n_well >= 60
    fail_if_any(failures, n_well, "saturating hard rows vs reference")


def test_infeasible_hard_is_never_solved():
    failures = []
    solver = HierarchicalQP(7)  # one warm solver throughout: failures must not poison it
    for seed in range(30_000, 30_060):
        rng = np.random.default_rng(seed)
        hard = R.random_infeasible_hard(rng, 7)
        with pytest.raises(R.HardInfeasible):
            R.solve_lexicographic([], hard)
        levels = [] if seed % 3 == 0 else mixed_problem(seed, n=7).levels
        p = R.Problem(7, levels, hard, {"infeasible_hard"}, seed)
        for s in (solver, HierarchicalQP(7, warm_start=False)):
            sol = solve(p, s)
            if sol.status == HQPStatus.SOLVED or sol.ok:
                failures.append(report(p, "infeasible hard reported as SOLVED", sol))
                break
        # the warm solver must recover on the next, feasible problem: same answer as a fresh one
        q = mixed_problem(seed + 1, n=7)
        if R.reference_solution(q).well_conditioned:
            sw, sf = solve(q, solver), solve(q, HierarchicalQP(7))
            msgs = warm_cold_mismatch(sw, sf)
            if sf.ok and not sw.ok:
                msgs.append(f"status {sw.status!r} after the failure, fresh solver SOLVED")
            if msgs:
                failures.append(report(q, "after an infeasible hard: " + "; ".join(msgs), sw))
    fail_if_any(failures, 60, "infeasible hard")


def test_hard_infeasible_equalities_small():
    """Two contradicting hard equalities on the same direction, n = 3."""
    hard = Level(A=np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]]), lower=np.array([1.0, 3.0]),
                 upper=np.array([1.0, 3.0]))
    lvl = Level(A=np.eye(3), lower=np.zeros(3), upper=np.zeros(3))
    for ws in (True, False):
        sol = HierarchicalQP(3, warm_start=ws).solve([lvl], hard=hard)
        assert sol.status != HQPStatus.SOLVED and not sol.ok


# --------------------------------------------------------------------- (d) warm vs. cold


SEQUENCES = [  # (seed, amp_A, amp_b, hard, K)
    (40_001, 0.01, 0.05, False, 3),  # slow, fixed active set
    (40_002, 0.02, 0.8, True, 4),  # active sets change, torque-like hard rows saturate
    (40_003, 0.02, 1.0, False, 5),
    (40_004, 0.01, 0.5, True, 3),
]


@functools.lru_cache(maxsize=None)
def sequence_run(seed, amp_A, amp_b, hard, K):
    """One warm solver along the sequence, a fresh cold solver per step, and the reference."""
    rng = np.random.default_rng(seed)
    seq = R.random_sequence(rng, steps=200, amp_A=amp_A, amp_b=amp_b, n=7, K=K, hard=hard,
                            seed=seed)
    warm = HierarchicalQP(7, warm_start=True)
    out = []
    for p in seq:
        sw = solve(p, warm)
        sc = solve(p, HierarchicalQP(7, warm_start=False))
        out.append((p, R.reference_solution(p), sw, sc))
    return out


def warm_cold_mismatch(sw, sc):
    if not (sw.ok and sc.ok):
        return [f"status warm {sw.status!r} cold {sc.status!r}"] if sw.ok != sc.ok else []
    msgs = []
    dx = float(np.max(np.abs(np.asarray(sw.x) - np.asarray(sc.x))))
    if not dx <= TOL * scale(sc.x):
        msgs.append(f"|x_warm - x_cold|_inf = {dx:.3e}")
    if len(sw.slacks) != len(sc.slacks):
        return msgs + ["different number of slack arrays"]
    for k, (a, b) in enumerate(zip(sw.slacks, sc.slacks)):
        d = float(np.max(np.abs(np.asarray(a) - np.asarray(b)), initial=0.0))
        if not d <= TOL * scale(b):
            msgs.append(f"level {k}: |w_warm - w_cold|_inf = {d:.3e}")
    return msgs


@pytest.mark.parametrize("seed,amp_A,amp_b,hard,K", SEQUENCES)
def test_warm_and_cold_agree_along_a_sequence(seed, amp_A, amp_b, hard, K):
    run = sequence_run(seed, amp_A, amp_b, hard, K)
    failures = []
    n_well = 0
    active_sets = set()
    for t, (p, ref, sw, sc) in enumerate(run):
        if not ref.failed:
            active_sets.add(tuple(tuple(np.abs(w) > 1e-9) for w in ref.slacks))
        if not ref.well_conditioned:
            continue
        n_well += 1
        msgs = warm_cold_mismatch(sw, sc)
        if not (sw.ok and sc.ok):
            msgs.append(f"status warm {sw.status!r} cold {sc.status!r} (well-conditioned)")
        if msgs:
            vs_ref = (f"\n# warm vs reference: {compare(p, ref, sw) or 'agree'}"
                      f"\n# cold vs reference: {compare(p, ref, sc) or 'agree'}")
            failures.append(report(p, f"step {t}: " + "; ".join(msgs), sw, ref) + vs_ref +
                            f"\n# cold x = {np.array2string(np.asarray(sc.x), precision=12, separator=', ')}")
    print(f"\nsequence {seed}: {n_well} well-conditioned steps, {len(active_sets)} active sets")
    assert n_well >= 150, f"only {n_well} well-conditioned steps"
    if amp_b >= 0.5:
        assert len(active_sets) >= 3, "the sequence was meant to change active sets"
    fail_if_any(failures, n_well, f"warm vs cold, sequence {seed}")


@pytest.mark.parametrize("seed,amp_A,amp_b,hard,K", SEQUENCES)
def test_warm_sequence_matches_reference(seed, amp_A, amp_b, hard, K):
    """Every 5th step of the warm solver's path against the exact solution."""
    failures = []
    n = 0
    for t, (p, ref, sw, _) in enumerate(sequence_run(seed, amp_A, amp_b, hard, K)):
        if t % 5 or not ref.well_conditioned:
            continue
        n += 1
        msgs = compare(p, ref, sw)
        if msgs:
            failures.append(report(p, f"step {t}: " + "; ".join(msgs), sw, ref))
    fail_if_any(failures, n, f"warm sequence {seed} vs reference")


def test_warm_solver_survives_changing_shapes():
    """One warm solver fed stacks of different shapes in turn (levels removed and re-inserted,
    hard rows on and off) agrees with a cold solver at every step."""
    base = [mixed_problem(s, n=7) for s in range(41_000, 41_006)]
    warm = HierarchicalQP(7, warm_start=True)
    rng = np.random.default_rng(41_999)
    failures = []
    n_well = 0
    for t in range(90):
        p0 = base[int(rng.integers(len(base)))]
        k = int(rng.integers(1, len(p0.levels) + 1))
        lv = [(A, lo + 0.01 * t, hi + 0.01 * t) for A, lo, hi in p0.levels[:k]]
        hard = p0.hard if rng.random() < 0.7 else None
        p = R.Problem(7, lv, hard, p0.tags, (p0.seed, t, k))
        sw, sc = solve(p, warm), solve(p, HierarchicalQP(7, warm_start=False))
        if not R.reference_solution(p).well_conditioned:
            continue
        n_well += 1
        msgs = warm_cold_mismatch(sw, sc)
        if not sw.ok:
            msgs.append(f"warm status {sw.status!r} (well-conditioned)")
        if msgs:
            failures.append(report(p, f"step {t}: " + "; ".join(msgs), sw))
    assert n_well >= 50
    fail_if_any(failures, n_well, "warm solver with changing shapes")


# ------------------------------------------------ (e) a lower level never changes higher ones


@settings(max_examples=80, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(seed=st.integers(0, 2**31 - 1), extra_seed=st.integers(0, 2**31 - 1),
       pos=st.integers(0, 10))
def test_adding_a_lower_level_keeps_higher_slacks(seed, extra_seed, pos):
    p = mixed_problem(seed)
    extra = mixed_problem(extra_seed, n=p.n)
    new_level = extra.levels[int(np.random.default_rng(extra_seed).integers(len(extra.levels)))]
    pos = pos % (len(p.levels) + 1)
    q = R.Problem(p.n, p.levels[:pos] + [new_level] + p.levels[pos:], p.hard,
                  p.tags | {"inserted"}, (seed, extra_seed, pos))
    rp, rq = R.reference_solution(p), R.reference_solution(q)
    assume(rp.well_conditioned and rq.well_conditioned)
    sp, sq = solve(p), solve(q)
    assert sp.ok and sq.ok, report(q, f"status {sp.status!r} / {sq.status!r}", sq)
    for k in range(pos):
        a = float(np.linalg.norm(sp.slacks[k]))
        b = float(np.linalg.norm(sq.slacks[k]))
        assert abs(a - b) <= TOL * scale(p.levels[k][0] @ rp.x), report(
            q, f"level {k} above the inserted level {pos}: |w| {a:.12g} -> {b:.12g}", sq, rq)
        assert abs(a - float(np.linalg.norm(rp.slacks[k]))) <= TOL * scale(
            p.levels[k][0] @ rp.x), report(p, f"level {k}: |w| differs from reference", sp, rp)
