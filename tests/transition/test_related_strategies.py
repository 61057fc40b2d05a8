"""The related methods of the paper's Sec. I-A as strategies ([8] idv, [9] jarquin, weighted),
against the independent reference (tests/reference_hqp.py) at the ends of a change, and the
changes they cannot carry out (not applicable, never a crash)."""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.transition.program_solver import ProgramSolver
from hqp_bench.transition.specs import blended_spec, plain_spec
from hqp_bench.transition.strategies import (STRATEGIES, NotApplicable, StackFacts, StrategyTick,
                                             strategy)
from hqp_bench.transition.strategies import merged
from hqp_bench.transition.strategies.idv import fixed_structure
from tests.reference_hqp import solve_lexicographic
from test_transition import N, random_robot_hard

TOL = 1e-6


def eq_task(rng, name, m, x0=None):
    """An equality task of m rows; with ``x0`` its target is reachable at x0 (consistent)."""
    A = rng.normal(size=(m, N))
    b = A @ x0 if x0 is not None else rng.normal(0, 5.0, m)
    return Level(A, b, b.copy(), name)


def tick_x(name, levels, plan, s, hard):
    """The q̈ a strategy commands at profile value s (solved as the controller does)."""
    strat = strategy(name)
    hqp = HierarchicalQP(N)
    if strat.solves_itself:
        st = strat.solve(StrategyTick(plan, s, lambda n: levels[n], hard, hqp))
        assert st.ok, st.message
        return st.x
    # the compiled core's tick program, as the controller solves the strategy's roots
    tick = ProgramSolver(hqp, hard, levels.__getitem__).solve(
        lambda b: strat.roots_of(plan, b, plain_spec(plan.old), plain_spec(plan.new),
                                 lambda: blended_spec(plan, b)), s)
    states = tick.states
    assert all(st.ok for st in states)
    return strat.combine(s, [st.x for st in states])


def reference(levels, stack, hard):
    x, _ = solve_lexicographic([levels[n] for n in stack], hard)
    return x


CHANGES = [  # (label, old, new): every kind of change on a 4-task stack
    ("swap-middle", ["A", "B", "C", "D"], ["A", "C", "B", "D"]),
    ("swap-top", ["A", "B", "C", "D"], ["B", "A", "C", "D"]),
    ("reversal", ["A", "B", "C"], ["C", "B", "A"]),
    ("rotation", ["C", "B", "A", "D"], ["A", "C", "B", "D"]),
    ("insert", ["A", "B", "C"], ["A", "X", "B", "C"]),
    ("remove", ["A", "B", "C", "D"], ["A", "C", "D"]),
    ("replace", ["A", "B", "C"], ["A", "X", "C"]),
]


@pytest.mark.parametrize("label,old,new", CHANGES)
@pytest.mark.parametrize("name", ["continuous", "interpolate", "idv"])
def test_exact_strategies_reproduce_the_strict_stacks_at_both_ends(name, label, old, new):
    """Conflicting equality tasks under the Panda's torque limits: s = 0 is the old stack, s = 1
    the new one, to 1e-6 of the independent solver."""
    rng = np.random.default_rng(7)
    for trial in range(3):
        levels = {n: eq_task(rng, n, int(rng.integers(1, 4))) for n in "ABCDX"}
        hard = random_robot_hard(rng) if trial else None
        plan = TransitionPlan.build(old, new)
        for s, stack in ((0.0, old), (1.0, new)):
            want = reference(levels, stack, hard)
            got = tick_x(name, levels, plan, s, hard)
            np.testing.assert_allclose(got, want, atol=TOL * (1 + np.abs(want).max()),
                                       err_msg=f"{name} {label} s={s}")


@pytest.mark.parametrize("label,old,new", [c for c in CHANGES if set(c[1]) == set(c[2])])
@pytest.mark.parametrize("name", ["jarquin", "weighted"])
def test_soft_strategies_are_the_strict_stacks_where_the_tasks_agree(name, label, old, new):
    """Tasks that can all be met at once (targets J x0): the weighted level loses nothing, so
    both ends are the strict stacks (the minimum-norm point of the same set)."""
    rng = np.random.default_rng(8)
    x0 = rng.normal(size=N)
    levels = {n: eq_task(rng, n, int(rng.integers(1, 3)), x0) for n in "ABCD"}
    plan = TransitionPlan.build(old, new)
    for s, stack in ((0.0, old), (1.0, new)):
        want = reference(levels, stack, None)
        np.testing.assert_allclose(tick_x(name, levels, plan, s, None), want,
                                   atol=TOL * (1 + np.abs(want).max()))


@pytest.mark.parametrize("name", ["jarquin", "weighted"])
def test_soft_strategies_approach_the_strict_stack_as_the_weight_ratio_falls(name, monkeypatch):
    """Conflicting tasks: the ends differ from the strict stacks by O(LEVEL_RATIO) — a soft
    priority is not a strict one — and the difference shrinks with the ratio."""
    rng = np.random.default_rng(9)
    levels = {n: eq_task(rng, n, 4) for n in "AB"}  # 8 rows on 7 columns: they conflict
    plan = TransitionPlan.build(["A", "B"], ["B", "A"])
    want = reference(levels, ["A", "B"], None)
    errors = []
    for ratio in (1e-2, 1e-4):
        monkeypatch.setattr(merged, "LEVEL_RATIO", ratio)
        errors.append(np.abs(tick_x(name, levels, plan, 0.0, None) - want).max())
    assert errors[0] > 1e-4  # not the strict stack
    assert errors[1] < errors[0] / 30


def test_jarquin_merges_only_the_changed_block_and_keeps_the_rest_strict():
    """The level above the swapped pair is met exactly, as in the strict stack (its slack is
    the strict one), while the pair is merged."""
    rng = np.random.default_rng(10)
    levels = {"A": eq_task(rng, "A", 3), "B": eq_task(rng, "B", 3), "C": eq_task(rng, "C", 3)}
    plan = TransitionPlan.build(["A", "B", "C"], ["A", "C", "B"])
    x = tick_x("jarquin", levels, plan, 0.5, None)
    _, slacks = solve_lexicographic([levels["A"]], None)
    np.testing.assert_allclose(np.linalg.norm(levels["A"].slack(x)), np.linalg.norm(slacks[0]),
                               atol=1e-7)


def test_idv_structure_holds_each_moving_task_twice():
    plan = TransitionPlan.build(["T2", "T3", "T1"], ["T3", "T2", "T1"])
    assert fixed_structure(plan) == (("T3", "arriving"), ("T2", "arriving"),
                                     ("T2", "departing"), ("T3", "departing"), ("T1", "kept"))
    insert = TransitionPlan.build(["a", "b"], ["a", "x", "b"])  # eq. 11: one arriving copy
    assert fixed_structure(insert) == (("a", "kept"), ("x", "arriving"), ("b", "kept"))


def test_the_related_methods_are_registered():
    assert STRATEGIES == ("continuous", "abrupt", "interpolate", "jarquin", "idv", "weighted")


@pytest.mark.parametrize("name,old,new,facts,reason", [
    ("jarquin", ("a", "b"), ("b", "a"), StackFacts(inequality=("joint_limits",)),
     "cannot handle inequality tasks"),
    ("jarquin", ("a", "b"), ("x", "a", "b"), StackFacts(), "inserts or removes a task"),
    ("idv", ("a", "b"), ("b", "a"), StackFacts(inequality=("obstacles",)), "inequality tasks"),
    ("weighted", ("a", "b"), ("b", "a"), StackFacts(split=("ee",)), "singular splits"),
])
def test_what_a_strategy_cannot_do_it_says(name, old, new, facts, reason):
    assert reason in strategy(name).applicable(old, new, facts)
    for other in ("continuous", "interpolate"):
        assert strategy(other).applicable(old, new, facts) == ""


def test_a_request_beyond_the_strategy_is_refused_with_its_reason():
    """In the controller: a NotApplicable (a ValueError) at the request, nothing queued."""
    from hqp_bench.scenario.build import build
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    b = build(load_scenario(resolve_scenario("joint_limit"), ["duration=0.01"]))
    ctrl = b.controller
    with pytest.raises(NotApplicable, match="strategy 'jarquin' is not applicable: \\[9\\] "
                       "cannot handle inequality tasks"):
        ctrl.swap("ee", "posture", start=0.0, duration=1.0, strategy="jarquin")
    assert not ctrl.schedule.queue
    ctrl.swap("ee", "posture", start=0.0, duration=1.0, strategy="continuous")
    assert len(ctrl.schedule.queue) == 1
