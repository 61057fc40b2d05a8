"""Torque limits in the reference cascades (docs/transitions.md, "Torque limits in the reference
cascades"): a reference of weight ``w = 1 - β`` takes its hard rows widened by ``1 / w``.

Checked against the independent solver of ``tests/reference_hqp.py`` (given the widened rows
explicitly), between the compiled tick program and :class:`CascadeSolver`, and between the
compiled and the reference core on the shipped swap3 (what ``ReferenceUse`` counts).
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.kernels import build as core
from hqp_bench.kernels import codes
from hqp_bench.kernels.codes import PRM_HEADER
from hqp_bench.kernels.workspace import Workspace
from hqp_bench.qp.damping import NO_DAMPING
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.scenario.build import build
from hqp_bench.scenario.loading import load_scenario, resolve_scenario
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.transition.betas import BetaSlots
from hqp_bench.transition.program import ONE_MINUS_S_SLOT, S_SLOT, TickProgram
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import Entry, blended_spec, plain_spec, reference_weight, widened_hard
from reference_hqp import solve_lexicographic

N = 7
#: |x| agreement between two exact solvers of one cascade (relative to max(1, |x|))
X_TOL = 1e-6


def _hard(rng: np.random.Generator, limit: float) -> Level:
    """Torque-limit-like hard rows ``-limit <= M x + h <= limit`` with a random SPD ``M``."""
    B = rng.normal(size=(N, N))
    M = B @ B.T + N * np.eye(N)
    h = rng.normal(0, 2.0, N)
    return Level(M, -limit - h, limit - h, "torque_limits")


def _levels(rng: np.random.Generator) -> dict[str, Level]:
    """Three equality tasks whose demands need far more than the hard rows allow."""
    out = {}
    for name, m in (("T0", 3), ("T1", 2), ("T2", 4)):
        A = rng.normal(size=(m, N))
        b = rng.normal(0, 40.0, m)
        out[name] = Level(A, b, b, name)
    return out


def test_widened_hard_rows() -> None:
    A = np.eye(3)
    hard = Level(A, np.array([-1.0, 2.0, -np.inf]), np.array([3.0, 2.0, 5.0]))
    assert widened_hard(hard, 1.0) is hard
    assert widened_hard(None, 0.5) is None
    half = widened_hard(hard, 0.5)
    # the two-sided row about its middle 1 by twice its half-width 2; equality and
    # one-sided rows as they are
    np.testing.assert_array_equal(half.lower, [-3.0, 2.0, -np.inf])
    np.testing.assert_array_equal(half.upper, [5.0, 2.0, 5.0])
    free = widened_hard(hard, 0.0)
    np.testing.assert_array_equal(free.lower, [-np.inf, 2.0, -np.inf])
    np.testing.assert_array_equal(free.upper, [np.inf, 2.0, 5.0])


def test_reference_weight_of_entries() -> None:
    old = plain_spec(["T0"])
    assert reference_weight(Entry("T1", 0.25, old), 1.0) == 0.75  # a transition entry's own
    # per-row β (avoidance level, singular split): the weight of the cascade it is in
    assert reference_weight(Entry("avoidance", (0.2, 0.9), old), 0.4) == 0.4


def test_within_the_limits_the_limited_optimum_is_the_unlimited_one() -> None:
    """What makes the endpoints exact: an unlimited lexicographic optimum that satisfies the
    limits is also the limited one (the independent solver, both ways)."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(40):
        levels = _levels(rng)
        for lvl in levels.values():  # demands small enough to be reachable
            lvl.lower[:] *= 0.05
        hard = _hard(rng, 30.0)
        triplets = [(lv.A, lv.lower, lv.upper) for lv in levels.values()]
        x_free = solve_lexicographic(triplets)[0]
        tau = hard.A @ x_free
        if not np.all((tau >= hard.lower) & (tau <= hard.upper)):
            continue
        x_lim = solve_lexicographic(triplets, (hard.A, hard.lower, hard.upper))[0]
        np.testing.assert_allclose(x_lim, x_free, atol=X_TOL * max(1.0, np.abs(x_free).max()))
        checked += 1
    assert checked >= 10


@pytest.mark.parametrize("old,new", [
    (["T0", "T1", "T2"], ["T1", "T0", "T2"]),   # adjacent swap (eq. 17)
    (["T2", "T1", "T0"], ["T0", "T2", "T1"]),   # any reordering
    (["T1", "T2"], ["T0", "T1", "T2"]),          # insertion on top (eq. 11)
])
def test_references_are_the_stacks_with_widened_limits(old, new) -> None:
    """With limits that bind, each reference cascade CascadeSolver solves is the independent
    solver's lexicographic optimum of that stack under the rows widened by 1 / w, and the
    compiled tick program returns the same blended solution and level solves."""
    rng = np.random.default_rng(17)
    levels = _levels(rng)
    hard = _hard(rng, 10.0)
    plan = TransitionPlan.build(old, new)
    hqp = HierarchicalQP(N, core="reference")
    K, ws = core.load(), Workspace(N)
    prog = TickProgram([blended_spec(plan, BetaSlots())], {("task", k): v.m for k, v in levels.items()},
                       {}, N, hard.m, "avoidance", 0, 0)
    for _, name, A, lo, hi in prog.views:
        A[:], lo[:], hi[:] = levels[name].A, levels[name].lower, levels[name].upper
    A, lo, hi = prog.hard
    A[:], lo[:], hi[:] = hard.A, hard.lower, hard.upper
    hqp.kernel_header(NO_DAMPING, prog.prm[:PRM_HEADER])  # the widening alone (exact references)
    bound = compared = 0
    for s in (0.1, 0.3, 0.5, 0.7, 0.9):
        cs = CascadeSolver(hqp, hard, lambda e: levels[e.task], damping=NO_DAMPING)
        st = cs.solve(blended_spec(plan, s), "blend")
        assert st.ok
        for (spec, weight), ref in cs.solved():
            if weight >= 1.0:
                continue
            wide = widened_hard(hard, weight)
            expect = solve_lexicographic([(levels[e.task].A, levels[e.task].lower,
                                           levels[e.task].upper) for e in spec],
                                         (wide.A, wide.lower, wide.upper))[0]
            np.testing.assert_allclose(ref.x, expect, atol=X_TOL * max(1.0, np.abs(expect).max()),
                                       err_msg=f"s={s}, weight {weight}")
            limited = solve_lexicographic([(levels[e.task].A, levels[e.task].lower,
                                            levels[e.task].upper) for e in spec],
                                          (hard.A, hard.lower, hard.upper))[0]
            if np.abs(limited - expect).max() > 1e-3 * max(1.0, np.abs(expect).max()):
                bound += 1  # the real limits bind in this reference: the widening matters
        prog.prm[S_SLOT], prog.prm[ONE_MINUS_S_SLOT] = s, 1.0 - s
        status = prog.run(K, ws)
        if status == codes.UNSETTLED:
            continue  # the kernel hands such a tick to CascadeSolver (the controller's path)
        assert status == codes.SOLVED
        np.testing.assert_allclose(prog.x(), st.x, atol=1e-9 * max(1.0, np.abs(st.x).max()),
                                   err_msg=f"s={s}")
        assert prog.n_qp == cs.n_qp
        compared += 1
    assert bound > 0  # the case exercises references the real limits would change
    assert compared >= 3


def test_reference_use_is_the_same_on_both_cores() -> None:
    """The compiled kernel's count of references beyond the limits (``tq[2, 0]``) against the
    reference core's (numpy) on the first 6.5 s of the shipped swap3 (the fold)."""
    uses = []
    for core_name in ("compiled", "reference"):
        sc = load_scenario(resolve_scenario("swap3"), [f"controller.core={core_name}",
                                                       "duration=6.5"])
        b = build(sc)
        plant, ctrl = b.plant, b.controller
        for _ in range(int(round(sc.duration / plant.dt))):
            state = plant.read()
            out = ctrl.step(state.t, state.q, state.qd)
            plant.write(out.tau)
            plant.step()
        uses.append(ctrl.reference_use)
    compiled, reference = uses
    assert compiled.transition_ticks == reference.transition_ticks > 0
    assert compiled.ticks_beyond == reference.ticks_beyond
    assert compiled.max_excess == pytest.approx(reference.max_excess, rel=1e-6)
