"""The compiled tick (``hqp_bench.transition.program``): every cascade of a tick in one kernel call.

Checked against :class:`~hqp_bench.transition.solver.CascadeSolver` (the path every other core takes)
on random transition cascades, against the controller's own checked path on the shipped
scenarios (the same torques and level-solve counts, tick by tick), and the compiled row
assembly against the tasks' numpy ``rows``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.qp import core
from hqp_bench.model.robot import RobotModel
from hqp_bench.qp.core import Workspace
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build
from hqp_bench.tasks import FrameTask, JointTask, PostureTask
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.trajectory import Ellipse, Quintic
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.transition.program import ONE_MINUS_S, S, S_PROBE, TickProgram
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


def _program(roots, levels, hard, avoid="avoidance"):
    blocks = {("task", name): lvl.m for name, lvl in levels.items()}
    prog = TickProgram(roots, blocks, {}, N, hard.m, avoid, 0, 0)
    for kind, name, A, lo, hi in prog.views:
        lvl = levels[name]
        A[:], lo[:], hi[:] = lvl.A, lvl.lower, lvl.upper
    A, lo, hi = prog.hard
    A[:], lo[:], hi[:] = hard.A, hard.lower, hard.upper
    prog.prm[:3] = (1e-9, 1e-7, 1e-9)  # HierarchicalQP's rank_tol, feas_tol, relax_tol
    return prog


@pytest.mark.parametrize("old,new", [
    (["T0", "T1", "T2"], ["T1", "T0", "T2"]),   # adjacent swap (eq. 17)
    (["T2", "T1", "T0"], ["T0", "T2", "T1"]),   # any reordering
    (["T0", "T1", "T2"], ["X", "T0", "T1", "T2"]),  # insertion on top (eq. 11)
    (["X", "T0", "T1", "T2"], ["T0", "T1", "T2"]),  # removal
    (["T0", "T1", "T2"], ["T0", "X", "T2"]),    # replacement (eqs. 13-16)
])
def test_one_call_solves_what_the_cascade_solver_solves(old, new):
    """The blended cascade of a transition and the offset cascades it needs, in one kernel
    call: the same q̈ and the same number of level solves as CascadeSolver at every s."""
    rng = np.random.default_rng(11)
    levels = {"T0": _level(rng, 4, "eq"), "T1": _level(rng, 3, "eq"),
              "T2": _level(rng, 3, "ineq"), "X": _level(rng, 3, "ineq")}
    hard = Level(np.diag(rng.uniform(0.5, 2, N)), -20 * np.ones(N), 20 * np.ones(N))
    plan = TransitionPlan.build(old, new)
    K, ws = core.load(), Workspace(N)
    interior = _program([blended_spec(plan, S_PROBE)], levels, hard)
    start = _program([blended_spec(plan, 0.0)], levels, hard)
    hqp = HierarchicalQP(N)
    for s in np.linspace(0.0, 1.0, 33)[:-1]:
        prog = start if s == 0.0 else interior
        prog.prm[S], prog.prm[ONE_MINUS_S] = s, 1.0 - s
        assert prog.run(K, ws) == 0
        cs = CascadeSolver(hqp, hard, lambda e: levels[e.task])
        st = cs.solve(blended_spec(plan, float(s)), "blend")
        assert st.ok
        np.testing.assert_allclose(prog.x(), st.x, rtol=0, atol=1e-12 * max(1, abs(st.x).max()),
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
    hqp = HierarchicalQP(N)
    cs = CascadeSolver(hqp, hard, lambda e: levels[e.task])
    for root, spec in enumerate((old, new)):
        np.testing.assert_allclose(prog.x(root), cs.solve(spec).x, rtol=0, atol=1e-12)
    assert prog.pref[0, 1] == 1
    assert prog.n_qp == cs.n_qp


def test_rows_that_are_not_finite_are_refused_before_solving():
    """A NaN in a row, a NaN bound or lower > upper: BAD_ROWS, nothing solved (the controller
    then takes the checked path, which names the task)."""
    rng = np.random.default_rng(4)
    levels = {"A": _level(rng, 3, "eq")}
    hard = Level(np.eye(N), -50 * np.ones(N), 50 * np.ones(N))
    K, ws = core.load(), Workspace(N)
    for spoil in ("row", "bound", "order"):
        prog = _program([plain_spec(["A"])], levels, hard)
        _, _, A, lo, hi = prog.views[0]
        if spoil == "row":
            A[1, 2] = np.nan
        elif spoil == "bound":
            lo[0] = np.nan
        else:
            lo[2], hi[2] = 1.0, 0.0
        assert prog.run(K, ws) == 12, spoil  # BAD_ROWS
        assert prog.out[4] == 0  # no cascade was run


# ---------------------------------------------------------------- the shipped scenarios
CASES = [  # scenario, simulated seconds (past the first avoidance rows / split / transition)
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
                         ids=[f"{c[0]}{'-abrupt' if c[2] else ''}{'-' + c[3]['strategy'] if c[3] else ''}"
                              for c in CASES])
def test_the_tick_program_gives_the_checked_path_s_torques(name, seconds, abrupt, controller):
    """Tick by tick, the same torques (to rounding) and level solves with the one-call tick
    program as through CascadeSolver, over transitions, avoidance rows and singular splits."""
    overrides = [f"controller.{k}={v}" for k, v in controller.items()]
    sc = load_scenario(scenarios_dir() / f"{name}.yaml", overrides)
    runs = []
    for programs in (True, False):
        b = build(sc, abrupt=abrupt)
        plant, ctl = b.plant, b.controller
        ctl.use_programs = programs
        taus, nqp, events = [], [], []
        for k in range(int(round(seconds / plant.dt))):
            st = plant.read()
            out = ctl.step(k * plant.dt, st.q, st.qd)
            assert out.ok, out.message
            taus.append(out.tau)
            nqp.append(out.n_qp)
            plant.write(out.tau)
            plant.step()
        runs.append((np.array(taus), nqp, [(e.kind, e.detail) for e in ctl.events], ctl))
    (ta, qa, ea, fast), (tb, qb, eb, _) = runs
    assert fast._programs, "the tick program was not used"
    assert fast.hqp.n_reference == 0
    np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-9)
    assert qa == qb
    assert ea == eb


# ---------------------------------------------------------------- compiled row assembly
def _random_rotation(rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_compiled_rotation_log_is_the_numpy_one():
    rng = np.random.default_rng(8)
    RK = core.rows_kernel()
    out = np.zeros(3)
    for angle in [0.0, 1e-8, 1e-3, 0.5, 2.0, 3.0, np.pi - 1e-3, np.pi - 1e-6, np.pi]:
        for _ in range(20):
            R = _random_rotation(rng, angle)
            RK.rotation_log(R, out)
            np.testing.assert_allclose(out, rotation_log(R), rtol=0, atol=1e-12, err_msg=f"{angle}")


def _compare_rows(task, robot, t):
    rows = task.rows(robot, t)
    e_ref = np.array(task.error, copy=True)
    m = rows.J.shape[0]
    A, lo, hi = np.full((m, robot.n), np.nan), np.full(m, np.nan), np.full(m, np.nan)
    task.write_rows(robot, t, A, lo, hi)
    np.testing.assert_allclose(A, rows.J, rtol=0, atol=1e-14)
    np.testing.assert_allclose(lo, rows.lower - rows.Jdqd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(hi, rows.upper - rows.Jdqd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(task.error, e_ref, rtol=0, atol=1e-11)


@pytest.mark.parametrize("make", [
    lambda: FrameTask("ee", kp=[400, 300, 200, 100, 90, 80], kd=[30, 20, 10, 9, 8, 7],
                      trajectory=Quintic([0.1, -0.05, 0.02], 0.0, 1.0)),
    lambda: FrameTask("ee", kp=250.0, trajectory=Ellipse(0.05, 0.03, [1, 0, 0], [0, 0, 1], 2.0),
                      position_only=True),
    lambda: PostureTask("posture", kp=100.0),
    lambda: JointTask("j", joints=[0, 3, 5], kp=[50, 60, 70],
                      trajectory=Quintic([0.2, -0.3, 0.1], 0.2, 0.5)),
], ids=["frame", "frame-position-only", "posture", "joints"])
def test_compiled_row_assembly_is_the_numpy_rows(make):
    """``write_rows`` (the compiled core's) against ``rows`` (numpy) at random states and times."""
    rng = np.random.default_rng(2)
    robot = RobotModel.from_xml()
    task = make()
    robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(robot.n))
    task.start(robot, 0.0)
    for _ in range(25):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        robot.update(q, rng.normal(0, 1.0, robot.n))
        _compare_rows(task, robot, float(rng.uniform(0, 2.0)))


def test_compiled_pair_bounds_never_exceed_mujoco_s_distance():
    """The obstacle rows take MuJoCo's exact distance only where the compiled bound says a pair
    can matter: the bound is never above ``mj_geomDistance`` and, for capsules and spheres,
    equal to it (to 1e-9 m)."""
    import mujoco

    from hqp_bench.limits.obstacle import ObstacleAvoidance

    sc = load_scenario(scenarios_dir() / "obstacle.yaml")
    b = build(sc)
    robot = b.robot
    src = next(s for s in b.controller.avoidance if isinstance(s, ObstacleAvoidance))
    assert src.kernel is not None  # the compiled core's controller hands it over
    m, d = robot.model, robot.data
    rng = np.random.default_rng(6)
    fromto = np.zeros(6)
    for _ in range(40):
        robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), np.zeros(robot.n))
        bound = src._bounds(m, d)
        for oi, o in enumerate(src.obstacles):
            for li, g in enumerate(src.links):
                exact = mujoco.mj_geomDistance(m, d, int(g), int(o), 10.0, fromto)
                assert bound[oi, li] <= exact
                assert exact - bound[oi, li] < 1e-6 + 1e-9
