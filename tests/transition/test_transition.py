"""Continuous task transitions (eqs. 11-18): endpoints, continuity, priority, QP counts."""

import itertools

import numpy as np
import pytest

from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.model.robot import RobotModel
from hqp_bench.transition.betas import S, BetaValues
from hqp_bench.transition.plans import ARRIVE, DEPART, KEEP, TransitionPlan
from hqp_bench.transition.profiles import PROFILES, Activation, smoothstep, tanh_sigmoid
from hqp_bench.transition.program_solver import ProgramSolver
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import Entry, blended_spec, plain_spec

N = 7
TOL = 1e-6


# ----------------------------------------------------------------------------- profiles


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_profiles_are_monotone_c1_and_exact_at_the_ends(name):
    f = PROFILES[name]
    s = np.linspace(-0.2, 1.2, 14001)
    v = np.array([f(x) for x in s])
    assert f(0.0) == 0.0 and f(1.0) == 1.0
    assert np.all(v[s <= 0] == 0.0) and np.all(v[s >= 1] == 1.0)
    assert np.all(np.diff(v) >= -1e-15), "not monotone"
    d = np.diff(v) / np.diff(s)
    # C¹: the numerical derivative has no jump anywhere (ends included)
    assert np.abs(np.diff(d)).max() < 0.02
    assert d[0] == 0.0 and abs(d[np.searchsorted(s, 0.0)]) < 1e-2 and abs(d[-1]) < 1e-12


def test_activation_from_start_and_duration():
    a = Activation(start=2.0, duration=4.0, profile="smoothstep")
    assert a(1.0) == 0.0 and a(2.0) == 0.0 and a(6.0) == 1.0 and a(7.0) == 1.0
    assert a(4.0) == pytest.approx(0.5)
    assert Activation(1.0, 0.0)(0.99) == 0.0 and Activation(1.0, 0.0)(1.0) == 1.0
    with pytest.raises(ValueError, match="unknown activation profile"):
        Activation(0.0, 1.0, profile="linear")
    with pytest.raises(ValueError, match="duration"):
        Activation(0.0, -1.0)


def test_tanh_profile_is_a_sigmoid():
    assert tanh_sigmoid(0.5) == pytest.approx(0.5)
    assert tanh_sigmoid(0.25) == pytest.approx(1.0 - tanh_sigmoid(0.75))
    assert smoothstep(0.5) == 0.5


# ----------------------------------------------------------------------------- plans


@pytest.mark.parametrize("old,new,order,kinds", [
    ("12", "21", "12", {"1": DEPART, "2": ARRIVE}),                      # eq. 17
    ("1", "2", "12", {"1": DEPART, "2": ARRIVE}),                        # eq. 13
    ("2", "12", "12", {"1": ARRIVE, "2": KEEP}),                         # eq. 11 insert
    ("12", "2", "12", {"1": DEPART, "2": KEEP}),                         # eq. 11 remove
    ("123", "1Y3", "12Y3", {"1": KEEP, "2": DEPART, "Y": ARRIVE, "3": KEEP}),  # eq. 16
    ("132", "231", "132", {"1": DEPART, "3": DEPART, "2": ARRIVE}),      # paper, 0-5 s
    ("231", "321", "231", {"2": DEPART, "3": ARRIVE, "1": KEEP}),        # paper, 6-16 s
    ("321", "132", "321", {"3": DEPART, "2": DEPART, "1": ARRIVE}),      # paper, 18-28 s
])
def test_plans(old, new, order, kinds):
    plan = TransitionPlan.build(list(old), list(new))
    assert "".join(plan.order) == order
    assert dict(plan.kind) == kinds


def test_plan_rejects_duplicates():
    with pytest.raises(ValueError, match="twice"):
        TransitionPlan.build(["a", "a"], ["a"])


# ----------------------------------------------------------------------------- cascades

ROBOT = RobotModel.from_xml()


def random_robot_hard(rng):
    """Torque-limit hard rows at a random robot state (M, h from the Panda model)."""
    lo, hi = ROBOT.limits.q_min, ROBOT.limits.q_max
    q = lo + (hi - lo) * rng.uniform(0.15, 0.85, N)
    ROBOT.update(q, rng.normal(0, 0.5, N))
    tau = ROBOT.limits.tau_max
    return Level(ROBOT.M.copy(), -tau - ROBOT.h, tau - ROBOT.h, "torque")


def random_task(rng, name, kind=None, m=None):
    kind = kind or rng.choice(["eq", "eq", "ineq", "mixed"])
    m = int(rng.integers(1, 4)) if m is None else m
    A = rng.normal(size=(m, N))
    b = rng.normal(0, 5.0, m)
    if kind == "eq":
        lo, hi = b, b.copy()
    elif kind == "ineq":
        lo, hi = b - rng.uniform(0, 2, m), b + rng.uniform(0, 2, m)
        if m > 1:
            hi[0] = np.inf
    else:
        lo, hi = b.copy(), b.copy()
        lo[0], hi[0] = -np.inf, b[0]
    return Level(A, lo, hi, name)


def solver_for(levels, hard=None):
    """The reference core's cascade solver."""
    return CascadeSolver(HierarchicalQP(N, core="reference"), hard, lambda e: levels[e.task])


def compiled_for(levels, hard=None):
    """The compiled core's: the controller's tick program."""
    return ProgramSolver(HierarchicalQP(N), hard, levels.__getitem__)


def solve(levels, spec_of, s, hard=None):
    """The cascade ``spec_of(s)`` by the compiled core (its tick program)."""
    return compiled_for(levels, hard).solve(lambda b: [spec_of(b)], s).states[0]


def transitions_of(names, rng):
    """(label, old, new) for insert / remove / replace / swap / rotation at top, middle, bottom."""
    n = len(names)
    out = []
    for where, k in (("top", 0), ("middle", n // 2), ("bottom", n - 1)):
        base = list(names)
        ins = base[:k] + ["X"] + base[k:]
        out.append((f"insert-{where}", base, ins))
        rem = base[:k] + base[k + 1:]
        out.append((f"remove-{where}", base, rem))
        rep = list(base)
        rep[k] = "X"
        out.append((f"replace-{where}", base, rep))
        j = min(k + 1, n - 1) if k < n - 1 else k - 1
        sw = list(base)
        sw[k], sw[j] = sw[j], sw[k]
        out.append((f"swap-{where}", base, sw))
    # the paper's rotation T3≺T2≺T1 -> T1≺T3≺T2 on the first three, and a reversal
    rot = [names[2], names[1], names[0]] + list(names[3:])
    out.append(("rotation", rot, [names[0], names[2], names[1]] + list(names[3:])))
    out.append(("reversal", list(names), list(reversed(names))))
    out.append(("combined", list(names), ["X"] + list(reversed(names[1:]))))
    return out


@pytest.mark.parametrize("n_tasks", [3, 4, 5])
def test_endpoints_reproduce_old_and_new_stacks(n_tasks):
    rng = np.random.default_rng(100 + n_tasks)
    checked = 0
    for trial in range(6):
        names = [f"T{i}" for i in range(n_tasks)]
        levels = {nm: random_task(rng, nm) for nm in names + ["X"]}
        hard = random_robot_hard(rng) if trial % 2 else None
        for label, old, new in transitions_of(names, rng):
            plan = TransitionPlan.build(old, new)
            x_old = solve(levels, lambda b: plain_spec(old), 0.0, hard)
            x_new = solve(levels, lambda b: plain_spec(new), 0.0, hard)
            b0 = solve(levels, lambda b: blended_spec(plan, b), 0.0, hard)
            b1 = solve(levels, lambda b: blended_spec(plan, b), 1.0, hard)
            assert x_old.ok and x_new.ok and b0.ok and b1.ok, label
            np.testing.assert_allclose(b0.x, x_old.x, atol=TOL * (1 + np.abs(x_old.x).max()),
                                       err_msg=f"{label}: β at start != old stack")
            np.testing.assert_allclose(b1.x, x_new.x, atol=TOL * (1 + np.abs(x_new.x).max()),
                                       err_msg=f"{label}: β at end != new stack")
            checked += 1
    assert checked >= 6 * 15


def sweep(levels, plan, strategy, hard=None, steps=1000):
    ps = compiled_for(levels, hard)  # the compiled core's tick programs
    xs = []
    for s in np.linspace(0.0, 1.0, steps + 1):
        if strategy == "continuous":
            st = ps.solve(lambda b: [blended_spec(plan, b)], float(s)).states[0]
            assert st.ok
            xs.append(st.x)
        elif strategy == "interpolate":
            a, b = ps.solve(lambda _: [plain_spec(plan.old), plain_spec(plan.new)], s).states
            xs.append((1 - s) * a.x + s * b.x)
        else:  # abrupt: the new stack from the first step on
            st = ps.solve(lambda _: [plain_spec(plan.old if s == 0.0 else plan.new)], s).states[0]
            xs.append(st.x)
    return np.array(xs)


@pytest.mark.parametrize("label", ["swap", "rotation", "insert", "remove", "replace"])
def test_continuity_under_a_beta_sweep(label):
    rng = np.random.default_rng(7)
    names = ["T0", "T1", "T2"]
    # conflicting tasks (4 + 4 + 3 rows on 7 DoF), so that every change of stack matters
    levels = {nm: random_task(rng, nm, "eq", m) for nm, m in zip(names, (4, 4, 3))}
    levels["X"] = random_task(rng, "X", "ineq", 3)
    old, new = {
        "swap": (names, ["T1", "T0", "T2"]),
        "rotation": (["T2", "T1", "T0"], ["T0", "T2", "T1"]),
        "insert": (names, ["X"] + names),
        "remove": (["X"] + names, names),
        "replace": (names, ["T0", "X", "T2"]),
    }[label]
    hard = random_robot_hard(rng)
    plan = TransitionPlan.build(old, new)
    ds = 1.0 / 1000
    jump = None
    for strategy in ("continuous", "interpolate", "abrupt"):
        xs = sweep(levels, plan, strategy, hard)
        step = np.abs(np.diff(xs, axis=0)).max(axis=1)
        span = np.abs(xs[-1] - xs[0]).max()
        lipschitz = 20.0 * max(span, 1.0)
        if strategy == "abrupt":
            jump = step.max()
            assert jump > lipschitz * ds * 10, "abrupt should jump"
        else:
            assert step.max() <= lipschitz * ds, f"{strategy}: step {step.max():.3g} > bound"
    assert jump is not None


def test_tasks_above_a_transition_keep_their_slack():
    """Levels above the transitioning tasks are untouched, also for an inequality task."""
    rng = np.random.default_rng(11)
    for trial in range(20):
        top = [random_task(rng, "A", "mixed"), random_task(rng, "B", "ineq")]
        mid = {"C": random_task(rng, "C", "ineq"), "D": random_task(rng, "D", "eq"),
               "X": random_task(rng, "X", "ineq")}
        levels = {lv.name: lv for lv in top} | mid
        hard = random_robot_hard(rng)
        ref = solve(levels, lambda b: plain_spec(["A", "B", "C", "D"]), 0.0, hard)
        for old, new in ((["A", "B", "C", "D"], ["A", "B", "D", "C"]),
                         (["A", "B", "C", "D"], ["A", "B", "X", "C", "D"]),
                         (["A", "B", "C", "D"], ["A", "B", "D"])):
            plan = TransitionPlan.build(old, new)
            for s in (0.1, 0.37, 0.5, 0.9):
                st = solve(levels, lambda b: blended_spec(plan, b), s, hard)
                assert st.ok
                for k in (0, 1):
                    np.testing.assert_allclose(np.linalg.norm(st.slacks[k]),
                                               np.linalg.norm(ref.slacks[k]), atol=1e-7)


def count_qps(levels, old, new, s=0.5):
    plan = TransitionPlan.build(old, new)
    cs = solver_for(levels)
    cs.solve(blended_spec(plan, s))
    tick = compiled_for(levels).solve(lambda b: [blended_spec(plan, b)], s)
    assert tick.n_qp == cs.n_qp, f"tick program {tick.n_qp} level solves, reference {cs.n_qp}"
    return cs.n_qp


def low_dim_levels(names, m=1):
    rng = np.random.default_rng(3)
    return {nm: Level(rng.normal(size=(m, N)), *(2 * [rng.normal(size=m)]), nm) for nm in names}


def test_qp_counts_match_the_paper_on_two_task_stacks():
    levels = low_dim_levels(["T1", "T2"], m=2)
    assert count_qps(levels, ["T1"], ["T2"]) == 4  # eq. (13)
    assert count_qps(levels, ["T1", "T2"], ["T2", "T1"]) == 6  # eq. (17)
    assert count_qps(levels, ["T2"], ["T1", "T2"]) == 3  # eq. (11): old cascade + blended


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_qp_count_formulas(n):
    names = [f"T{i}" for i in range(1, n + 1)]
    levels = low_dim_levels(names + ["X"], m=1)
    for k in range(1, n + 1):  # 1-based level
        i = k - 1
        if k < n:
            sw = list(names)
            sw[i], sw[i + 1] = sw[i + 1], sw[i]
            assert count_qps(levels, names, sw) == 3 * n - 2 * k + 2, f"swap k={k}"
        rep = list(names)
        rep[i] = "X"
        assert count_qps(levels, names, rep) == 3 * n - 2 * k + 3, f"replace k={k}"
        ins = names[:i] + ["X"] + names[i:]
        assert count_qps(levels, names, ins) == 2 * n - k + 2, f"insert k={k}"
        rem = names[:i] + names[i + 1:]
        assert count_qps(levels, names, rem) == 2 * n - k, f"remove k={k}"
    # no transition: one cascade
    cs = solver_for(levels)
    cs.solve(plain_spec(names))
    assert cs.n_qp == n


def test_general_reorder_count():
    """Any reorder: shared prefix p, then old, new and blended cascades below it."""
    names = ["T1", "T2", "T3", "T4", "T5"]
    levels = low_dim_levels(names, m=1)
    for perm in itertools.permutations(names):
        perm = list(perm)
        if perm == names:
            continue
        p = next(i for i in range(5) if perm[i] != names[i])
        plan = TransitionPlan.build(names, perm)
        has_arrive = any(plan.kind[t] == ARRIVE for t in plan.order)
        has_depart = any(plan.kind[t] == DEPART for t in plan.order)
        expected = p + (5 - p) * (1 + has_arrive + has_depart)
        assert count_qps(levels, names, perm) == expected, perm


# ----------------------------------------------------------------------------- shared work


def test_blended_entry_without_freedom_skips_its_offset_cascade():
    """A full-rank top level leaves no freedom: the blended level below cannot move x, so its
    offset cascade is not solved (one QP, not three) and x is the top level's solution."""
    rng = np.random.default_rng(11)
    top = Level(rng.normal(size=(N, N)), *(2 * [rng.normal(size=N)]), "top")
    low = Level(rng.normal(size=(2, N)), *(2 * [rng.normal(size=2)]), "low")
    levels = {"top": top, "low": low}
    def spec_of(betas):  # "low" arriving: β = s
        return (plain_spec(["top"])[0], Entry("low", betas.beta(S), plain_spec(["low", "top"])))

    cs = solver_for(levels)
    st = cs.solve(spec_of(BetaValues(0.3)))
    tick = compiled_for(levels).solve(lambda b: [spec_of(b)], 0.3)
    for st, n_qp in ((st, cs.n_qp), (tick.states[0], tick.n_qp)):  # reference, compiled
        assert st.ok and n_qp == 1
        np.testing.assert_allclose(st.x, np.linalg.solve(top.A, top.lower), atol=1e-10)
        assert st.freedom == [N, 0]


def test_shared_factorisation_gives_the_answer_of_a_fresh_solver():
    """A blended level shares its rows (the same array) with its plain twin: the second cascade
    reuses the factorisation and the null space it leaves, and still gets exactly the answer
    a solver that factorises everything anew gets."""
    rng = np.random.default_rng(12)
    A1, A2, A3 = (rng.normal(size=(m, N)) for m in (3, 2, 1))
    b1, b1_blend, b2, b3 = (rng.normal(size=k) for k in (3, 3, 2, 1))
    hqp = HierarchicalQP(N)
    s0 = hqp.begin(share_factorisations=True)
    plain = hqp.finish(hqp.push(hqp.push(hqp.push(s0, Level.equality(A1, b1)), Level.equality(A2, b2)),
                                Level.equality(A3, b3)))
    n_factors = len(s0.factors)
    blend = hqp.finish(hqp.push(hqp.push(hqp.push(s0, Level.equality(A1, b1_blend)),
                                         Level.equality(A2, b2)), Level.equality(A3, b3)))
    assert len(s0.factors) == n_factors == 3  # nothing factorised twice
    fresh = HierarchicalQP(N).solve([Level(A1.copy(), b1_blend, b1_blend), Level(A2.copy(), b2, b2),
                                     Level(A3.copy(), b3, b3)])
    np.testing.assert_allclose(blend.x, fresh.x, rtol=0, atol=1e-12)
    assert not np.allclose(plain.x, blend.x)


def test_entries_are_immutable_values():
    a = Entry("T1", 0.5, plain_spec(["T2"]))
    b = Entry("T1", 0.5, plain_spec(["T2"]))
    assert a == b and hash(a) == hash(b) and a is not b
    assert a != Entry("T1", 0.5, plain_spec(["T3"])) and a != Entry("T1", 0.25, plain_spec(["T2"]))
    assert {a: 1}[b] == 1
    with pytest.raises(AttributeError):
        a.beta = 1.0


def test_states_without_sharing_see_rows_changed_in_place():
    """Without ``share_factorisations`` (the default of ``begin``) nothing is cached: a state
    kept and continued from after a Jacobian buffer was updated in place sees the new rows."""
    rng = np.random.default_rng(13)
    J, b = rng.normal(size=(3, N)), rng.normal(size=3)
    hqp = HierarchicalQP(N)
    s0 = hqp.begin()
    assert s0.factors is None
    x1 = hqp.finish(hqp.push(s0, Level.equality(J, b))).x
    J[:] = rng.normal(size=(3, N))  # the same array, new rows
    x2 = hqp.finish(hqp.push(s0, Level.equality(J, b))).x
    np.testing.assert_allclose(J @ x2, b, atol=1e-10)
    assert not np.allclose(x1, x2)


def test_entries_copy_and_pickle():
    import copy
    import pickle

    e = Entry("T1", (1.0, 0.5), plain_spec(["T2", "T3"]), "split")
    for clone in (copy.copy(e), copy.deepcopy(e), pickle.loads(pickle.dumps(e))):
        assert clone == e and hash(clone) == hash(e)
