"""The compiled tick (``hqp_bench.transition.program``): every cascade of a tick in one kernel call.

Checked against :class:`~hqp_bench.transition.solver.CascadeSolver` (the path every other core takes)
on random transition cascades, and against the controller's own checked path on the shipped
scenarios (the same torques and level-solve counts, tick by tick) and on a task whose rows turn
NaN. The compiled row assembly against the tasks' numpy ``rows`` is in ``test_program_rows.py``,
the obstacle pair bounds in ``test_program_pairs.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.kernels import build as core
from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels.codes import PRM_HEADER
from hqp_bench.kernels.workspace import Workspace
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.transition.betas import BetaSlots
from hqp_bench.transition.program import ONE_MINUS_S_SLOT, S_SLOT, TickProgram
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import blended_spec, plain_spec

N = 7


def _level(rng, m, kind):
    A = rng.normal(size=(m, N))
    b = rng.normal(0, 5.0, m)
    if kind == "eq":
        return Level(A, b, b)
    lo, hi = b - rng.uniform(0, 2, m), b + rng.uniform(0, 2, m)
    lo[0] = -np.inf  # a one-sided row: its infinite bound stays infinite when blended
    return Level(A, lo, hi)


def _program(roots, levels, hard, avoid="avoidance", damping=TransitionDamping()):
    blocks = {("task", name): lvl.m for name, lvl in levels.items()}
    prog = TickProgram(roots, blocks, {}, N, hard.m, avoid, 0, 0)
    for kind, name, A, lo, hi in prog.views:
        lvl = levels[name]
        A[:], lo[:], hi[:] = lvl.A, lvl.lower, lvl.upper
    A, lo, hi = prog.hard
    A[:], lo[:], hi[:] = hard.A, hard.lower, hard.upper
    # HierarchicalQP's rank_tol, feas_tol, relax_tol and the reference cascades' damping
    HierarchicalQP(N, core="reference").kernel_header(damping, prog.prm[:PRM_HEADER])
    return prog


@pytest.mark.parametrize("old,new", [
    (["T0", "T1", "T2"], ["T1", "T0", "T2"]),   # adjacent swap (eq. 17)
    (["T2", "T1", "T0"], ["T0", "T2", "T1"]),   # any reordering
    (["T0", "T1", "T2"], ["X", "T0", "T1", "T2"]),  # insertion on top (eq. 11)
    (["X", "T0", "T1", "T2"], ["T0", "T1", "T2"]),  # removal
    (["T0", "T1", "T2"], ["T0", "X", "T2"]),    # replacement (eqs. 13-16)
])
@pytest.mark.parametrize("damping", [NO_DAMPING, TransitionDamping(), TransitionDamping(1.0, 0.5)],
                         ids=["exact", "damped", "strongly damped"])
def test_one_call_solves_what_the_cascade_solver_solves(old, new, damping):
    """The blended cascade of a transition and the offset cascades it needs, in one kernel
    call: the same q̈ and the same number of level solves as CascadeSolver at every s, with
    the reference cascades exact or damped (the kernel's damping against the numpy one)."""
    rng = np.random.default_rng(11)
    levels = {"T0": _level(rng, 4, "eq"), "T1": _level(rng, 3, "eq"),
              "T2": _level(rng, 3, "ineq"), "X": _level(rng, 3, "ineq")}
    hard = Level(np.diag(rng.uniform(0.5, 2, N)), -20 * np.ones(N), 20 * np.ones(N))
    plan = TransitionPlan.build(old, new)
    K, ws = core.load(), Workspace(N)
    interior = _program([blended_spec(plan, BetaSlots())], levels, hard, damping=damping)
    start = _program([blended_spec(plan, BetaSlots(start=True))], levels, hard, damping=damping)
    hqp = HierarchicalQP(N, core="reference")  # the numpy cascade, not the kernel itself
    for s in [0.0, 1e-300, 1e-25, 1e-17] + list(np.linspace(0.0, 1.0, 33)[1:-1]):
        prog = start if 1.0 - s >= 1.0 else interior
        prog.prm[S_SLOT], prog.prm[ONE_MINUS_S_SLOT] = s, 1.0 - s
        assert prog.run(K, ws) == 0
        cs = CascadeSolver(hqp, hard, lambda e: levels[e.task], damping=damping)
        st = cs.solve(blended_spec(plan, float(s)), "blend")
        assert st.ok
        np.testing.assert_allclose(prog.x(), st.x, rtol=0, atol=1e-9 * max(1, abs(st.x).max()),
                                   err_msg=f"s={s}")
        assert prog.n_qp == cs.n_qp, f"s={s}: {prog.n_qp} level solves vs {cs.n_qp}"


def test_several_roots_share_their_prefix():
    """Two cascades wanted at once (the interpolate strategy's old and new stacks): both
    solved, their common first level once."""
    rng = np.random.default_rng(3)
    levels = {"A": _level(rng, 2, "eq"), "B": _level(rng, 2, "eq"), "C": _level(rng, 2, "eq")}
    hard = Level(np.eye(N), -50 * np.ones(N), 50 * np.ones(N))
    old, new = plain_spec(["A", "B", "C"]), plain_spec(["A", "C", "B"])
    prog = _program([old, new], levels, hard)
    assert prog.run(core.load(), Workspace(N)) == 0
    hqp = HierarchicalQP(N, core="reference")
    cs = CascadeSolver(hqp, hard, lambda e: levels[e.task])
    for root, spec in enumerate((old, new)):
        np.testing.assert_allclose(prog.x(root), cs.solve(spec).x, rtol=0, atol=1e-9)
    assert prog.pref[0, 1] == 1
    assert prog.n_qp == cs.n_qp


def test_rows_that_are_not_finite_are_refused_before_solving():
    """A NaN in a row, a NaN bound, lower > upper or an unreachable bound: BAD_ROWS, nothing
    solved (the controller then takes the checked path, which names the task)."""
    rng = np.random.default_rng(4)
    levels = {"A": _level(rng, 3, "eq")}
    hard = Level(np.eye(N), -50 * np.ones(N), 50 * np.ones(N))
    K, ws = core.load(), Workspace(N)
    for spoil in ("row", "bound", "order", "+inf", "-inf"):
        prog = _program([plain_spec(["A"])], levels, hard)
        _, _, A, lo, hi = prog.views[0]
        if spoil == "row":
            A[1, 2] = np.nan
        elif spoil == "bound":
            lo[0] = np.nan
        elif spoil == "order":
            lo[2], hi[2] = 1.0, 0.0
        elif spoil == "+inf":  # unreachable: (inf, inf)
            lo[1] = hi[1] = np.inf
        else:  # (-inf, -inf)
            lo[1] = hi[1] = -np.inf
        assert prog.run(K, ws) == 12, spoil  # BAD_ROWS
        assert prog.out[4] == 0  # no cascade was run


# ---------------------------------------------------------------- the shipped scenarios
CASES = [  # scenario, simulated seconds (past the first avoidance rows / split / transition)
    ("singularity", 4.3, False, {"swap": ("ee", "posture", 3.95, 2.0)}),  # in the split
    ("swap3", 0.6, False, {}),
    ("swap3", 0.4, False, {"strategy": "interpolate"}),
    ("swap3", 0.3, True, {}),
    ("joint_limit", 2.1, False, {}),
    ("obstacle", 1.5, False, {}),
    ("obstacle", 1.5, True, {}),
    ("singularity", 4.2, False, {}),
    ("singularity", 4.2, True, {}),
]


@pytest.mark.parametrize("name,seconds,abrupt,controller", CASES,
                         ids=[f"{c[0]}{'-abrupt' if c[2] else ''}"
                              f"{''.join('-' + k for k in c[3])}" for c in CASES])
def test_the_tick_program_gives_the_checked_path_s_torques(name, seconds, abrupt, controller):
    """Tick by tick, the same torques (to rounding) and level solves with the one-call tick
    program as through CascadeSolver, over transitions, avoidance rows and singular splits
    (also a transition that starts during a split, off the tick grid)."""
    controller = dict(controller)
    swap = controller.pop("swap", None)
    # (the drives only saturate: the abrupt cases trip the Panda's torque-rate reflex inside
    # their window, and the checked path is compared on the controller's closed loop)
    overrides = [f"controller.{k}={v}" for k, v in controller.items()] + ["drives.reflexes=false"]
    sc = load_scenario(scenarios_dir() / f"{name}.yaml", overrides)
    runs = []
    for programs in (True, False):
        b = build(sc, abrupt=abrupt)
        plant, ctl = b.plant, b.controller
        ctl.use_programs = programs
        if swap:  # the plant's clock passes 3.95 s by ~1e-13 s: 1 - s rounds to 1 on that tick
            ctl.swap(*swap)
        taus, nqp, missed = [], [], []
        for k in range(int(round(seconds / plant.dt))):
            st = plant.read()
            before = ctl.n_program_misses
            out = ctl.step(st.t, st.q, st.qd)  # the plant's clock, as the loop (sim.run) uses
            assert out.ok, out.message
            taus.append(out.tau)
            nqp.append(out.n_qp)
            missed.append(ctl.n_program_misses > before)
            plant.write(out.tau)
            plant.step()
        runs.append((np.array(taus), nqp, [(e.kind, e.detail) for e in ctl.events], ctl, missed))
    (ta, qa, ea, fast, missed), (tb, qb, eb, _, _) = runs
    assert fast.programs.programs, "the tick program was not used"
    # every tick the program did not settle was a level handed to the QP backend (none a
    # refused row); the shipped scenarios have none (the swap inside the split has a few)
    assert fast.n_program_misses == fast.hqp.n_reference
    if not swap:
        assert fast.n_program_misses == 0
    # (ticks handed to the QP backend are solved by its iterations, to ~1e-9 relative, along
    # two different paths: there the two runs may part by that much)
    np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-6 if any(missed) else 1e-9)
    # level solves: the same on every tick the program settled (a handed-over tick counts the
    # reference core's solves on one path, the kernel's and the reference's on the other)
    assert [a for a, m in zip(qa, missed) if not m] == [b for b, m in zip(qb, missed) if not m]
    assert ea == eb


def test_a_nan_row_takes_the_checked_path_and_its_outcome():
    """A task whose rows turn NaN: with the tick program the tick ends exactly as without it
    (the checked path's named error)."""
    outcomes = []
    for programs in (True, False):
        robot = RobotModel.from_xml()
        from hqp_bench.control.controller import Controller

        post = PostureTask("posture", kp=100.0)
        ctl = Controller(robot, [FrameTask("ee"), post], ["ee", "posture"])
        ctl.use_programs = programs
        q = np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8])
        ctl.step(0.0, q, np.zeros(7))
        post.origin[2] = np.nan  # the posture reference is broken from now on
        try:
            out = ctl.step(0.0005, q, np.zeros(7))
            outcomes.append(("out", out.status, out.fallback, out.message))
        except ValueError as exc:
            outcomes.append(("raised", str(exc)))
    assert outcomes[0] == outcomes[1]
    assert "posture" in str(outcomes[0])


def test_a_task_must_say_how_many_rows_it_gives():
    from hqp_bench.control.controller import Controller
    from hqp_bench.tasks.base import Task, TaskRows

    class NoDim(Task):
        def rows(self, robot, t):
            return TaskRows(np.eye(2, robot.n), np.zeros(2), np.zeros(2), np.zeros(2))

    class WrongDim(NoDim):
        dim = 3

    robot = RobotModel.from_xml()
    with pytest.raises(ValueError, match="task 'a': dim must be its number of rows"):
        Controller(robot, [NoDim("a")], ["a"])
    ctl = Controller(robot, [WrongDim("w")], ["w"])
    q = np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8])
    with pytest.raises(ValueError, match="task 'w': rows\\(\\) gave a 2x7 J; its dim is 3"):
        ctl.step(0.0, q, np.zeros(7))
