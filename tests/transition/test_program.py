"""The compiled tick (``hqp_bench.transition.program``): every cascade of a tick in one kernel call.

Checked against :class:`~hqp_bench.transition.solver.CascadeSolver` (the path every other core takes)
on random transition cascades, against the controller's own checked path on the shipped
scenarios (the same torques and level-solve counts, tick by tick), and the compiled row
assembly against the tasks' numpy ``rows``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.kernels import build as core
from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels import codes
from hqp_bench.kernels.codes import PRM_HEADER
from hqp_bench.kernels.workspace import Workspace
from hqp_bench.qp.damping import NO_DAMPING, TransitionDamping
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build
from hqp_bench.tasks import FrameTask, JointTask, PostureTask
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.trajectory import Ellipse, Hold, Quintic, ellipse_phase, quintic_scaling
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
    # the norm the kernel returns is the trace's error column; setting the error anew (as
    # rows() does) takes the norm of the new one
    assert task.error_norm == pytest.approx(np.linalg.norm(e_ref), rel=1e-12, abs=1e-14)
    task.error = np.full(task.error.shape, 2.0)
    assert task.error_norm == pytest.approx(2.0 * np.sqrt(task.error.size), rel=1e-15)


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


def test_the_kernel_s_quintic_scaling_is_the_python_one_to_the_bit():
    """(mutation: ``(1 - u) ** 2``, the C library's pow, on the Python side differs in about
    one t in 2,000)"""
    RK = core.rows_kernel()
    rng = np.random.default_rng(11)
    for t0, duration in ((0.5, 2.0), (0.0, 0.37), (1.0, 0.0)):
        for t in rng.uniform(t0 - 0.5, t0 + duration + 0.5, 20000):
            assert RK.task_rows._quintic_scaling(t, t0, duration) == quintic_scaling(t, t0, duration), t


_RUNS_AFTER_LOAD = """
import json, sys
import numpy as np
from hqp_bench.kernels import build as core
from hqp_bench.model.robot import RobotModel
from hqp_bench.resources import scenarios_dir
from hqp_bench.runs.sim import run
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build
from hqp_bench.tasks.posture import JointTask
from hqp_bench.trajectory import Ellipse


def specialisations():
    out = {}
    for module in (core.load(), core.rows_kernel()):
        for name, f in vars(module).items():
            if hasattr(f, "overloads") and getattr(f, "py_func", None) is not None:
                out[f"{module.__name__}.{name}"] = {str(k) for k in f.overloads}
    return out


before = specialisations()
for name, seconds in (("singularity", 4.3), ("obstacle", 1.5), ("joint_limit", 2.1),
                      ("swap3", 0.6)):
    b = build(load_scenario(scenarios_dir() / f"{name}.yaml", []))
    tr = run(b.plant, b.controller, seconds, ee_task=b.ee_task)
    assert not tr.error and b.controller.n_program_misses == 0, name
robot = RobotModel.from_xml()
robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(robot.n))
task = JointTask("j", joints=[0, 3, 5], kp=50.0,
                 trajectory=Ellipse(0.05, 0.1, [1, 0, 0], [0, 0.6, 0.8], 0.7, 0.1, 0.5))
task.start(robot, 0.0)
task.write_rows(robot, 0.3, np.zeros((3, robot.n)), np.zeros(3), np.zeros(3))
after = specialisations()
print(json.dumps({k: sorted(v - before[k]) for k, v in after.items() if v - before[k]}))
"""


def test_the_runs_need_no_kernel_but_those_built_at_load():
    """The ticks of the shipped runs (the singularity split, obstacle and joint-limit rows, a
    transition, the ellipse) call only specialisations ``core.load`` built or loaded: one of
    another argument type (a read-only array, another integer width) would be compiled inside
    the loop, at the first tick that meets it (mutation: the ellipse's packed vector made
    read-only recompiles the frame task's kernel). In a fresh interpreter, so that nothing
    another test compiled can stand in for what load built."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _RUNS_AFTER_LOAD], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.splitlines()[-1]) == {}


def test_the_kernel_s_ellipse_phase_is_the_python_one_to_the_bit():
    """(mutation: ``u ** 4`` on the Python side)"""
    RK = core.rows_kernel()
    rng = np.random.default_rng(12)
    for ramp, period in ((1.0, 8.0), (0.37, 0.5), (0.0, 2.0)):
        for tau in rng.uniform(-0.5, ramp + 1.0, 20000):
            s, sd, _ = quintic_scaling(tau, 0.0, ramp)
            assert RK.task_rows._ellipse_phase(tau, ramp, period, s, sd) == \
                ellipse_phase(tau, ramp, period, s, sd), tau


@pytest.mark.parametrize("make", [
    lambda traj: FrameTask("ee", kp=[400, 300, 200, 100, 90, 80], trajectory=traj),
    lambda traj: FrameTask("ee", kp=250.0, trajectory=traj, position_only=True),
    lambda traj: JointTask("j", joints=[0, 3, 5], kp=[50, 60, 70],
                           trajectory=traj),
], ids=["frame", "frame-position-only", "joints"])
@pytest.mark.parametrize("traj", [Hold(3), Quintic([0.1, -0.05, 0.02], 0.1, 0.8),
                                  Quintic([0.2, 0.0, -0.1], 0.5, 0.0),
                                  Ellipse(0.05, 0.1, [1, 0, 0], [0, 0.6, 0.8], 0.7, 0.1, 0.5),
                                  Ellipse(0.2, 0.03, [0, -1, 0], [0.6, 0, 0.8], 0.4, 0.3, 0.0)],
                         ids=["hold", "quintic", "quintic-step", "ellipse", "ellipse-no-ramp"])
def test_a_trajectory_the_kernel_evaluates_gives_the_rows_of_its_samples(make, traj, monkeypatch):
    """The kinds with a ``kernel_form`` (evaluated in the compiled row assembly) against the
    same task handed its samples (``sample_into``, the path of every other kind), to the bit,
    over the whole profile."""
    from hqp_bench.trajectory import Trajectory

    robot = RobotModel.from_xml()
    rng = np.random.default_rng(5)
    given, own = make(traj), make(traj)
    robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(robot.n))
    given.start(robot, 0.0)
    own.start(robot, 0.0)
    m = own.dim
    for t in np.linspace(0.0, 1.2, 97):
        robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), rng.normal(0, 1.0, robot.n))
        out = []
        for task, form in ((own, None), (given, Trajectory.kernel_form)):
            if form is not None:
                monkeypatch.setattr(type(task.trajectory), "kernel_form", form)
            A, lo, hi = np.full((m, robot.n), np.nan), np.full(m, np.nan), np.full(m, np.nan)
            task.write_rows(robot, float(t), A, lo, hi)
            out.append((A, lo, hi, task.error.copy(), task.error_norm))
            monkeypatch.undo()
        for a, b in zip(*out):
            np.testing.assert_array_equal(a, b, err_msg=f"t={t}")


class _HalfSpeedQuintic(Quintic):
    """A user's kind built on a built-in one, with a sample of its own."""

    def sample(self, t):
        off, vel, acc = super().sample(0.5 * t)
        return off, 0.5 * vel, 0.25 * acc


class _LaggingEllipse(Ellipse):
    def _phase(self, t):
        return super()._phase(t - 0.05)


class _SwayingHold(Hold):
    def sample(self, t):
        off = np.full(self.dim, 0.01 * np.sin(t))
        return off, np.full(self.dim, 0.01 * np.cos(t)), -off


@pytest.mark.parametrize("make", [
    lambda: FrameTask("ee", kp=300.0, trajectory=_HalfSpeedQuintic([0.1, 0.0, -0.05], 0.0, 1.0)),
    lambda: JointTask("j", joints=[1, 2], kp=80.0, trajectory=_SwayingHold(2)),
    lambda: FrameTask("ee", kp=300.0, trajectory=_LaggingEllipse(0.1, 0.05, [1, 0, 0],
                                                                 [0, 1, 0], 1.0, 0.0, 0.3)),
], ids=["frame-quintic-subclass", "joints-hold-subclass", "frame-ellipse-phase-subclass"])
def test_a_subclass_of_a_built_in_kind_with_its_own_sample_is_sampled(make):
    """A kind derived from one the kernel evaluates, overriding ``sample``, gives the rows of
    its own ``sample`` (mutation: inheriting the kernel form gives the parent's)."""
    robot = RobotModel.from_xml()
    task = make()
    robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(robot.n))
    task.start(robot, 0.0)
    assert task.trajectory.kernel_form() is None
    rng = np.random.default_rng(4)
    for t in (0.1, 0.4, 0.9, 1.5):
        robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), rng.normal(0, 1.0, robot.n))
        _compare_rows(task, robot, t)


def test_a_frame_task_given_another_robot_model_writes_that_model_s_rows():
    """The frame task keeps views of its site in the model's data; given another model's data
    it takes that one's (mutation: keeping the first model's gives the first model's rows)."""
    first, other = RobotModel.from_xml(), RobotModel.from_xml()
    task = FrameTask("ee", kp=300.0, trajectory=Quintic([0.05, 0.0, -0.05], 0.0, 1.0))
    first.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(first.n))
    task.start(first, 0.0)
    _compare_rows(task, first, 0.2)
    other.update(np.array([0.4, 0.2, -0.3, -1.5, 0.2, 2.2, 0.1]), np.full(other.n, 0.3))
    _compare_rows(task, other, 0.4)
    _compare_rows(task, first, 0.6)


def test_compiled_torque_is_the_numpy_one():
    """``τ = M q̈ + h`` (eq. 6, clipped) of the compiled core (the tick program's ``_torque``,
    which the controller also calls for a q̈ the program does not form) against numpy, at
    random states; a non-finite q̈ or τ is reported (status NON_FINITE)."""
    rng = np.random.default_rng(5)
    K = core.load()
    robot = RobotModel.from_xml()
    n, tau_max = robot.n, robot.limits.tau_max
    clipped = 0

    def torque(M, h, qdd, limits):
        tq, out = np.full((2, n), np.nan), np.zeros(1, dtype=np.int64)
        K._torque(M, h, limits, qdd, tq, out)
        return tq, int(out[0])

    for _ in range(25):
        robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), rng.normal(0, 1.0, n))
        M, h = robot.M, robot.h
        qdd = rng.normal(0, 50.0, n)  # large enough that some joints saturate
        clipped += int(np.any(np.abs(M @ qdd + h) > tau_max))
        for limits in (np.zeros(0), tau_max):
            tq, status = torque(M, h, qdd, limits)
            assert status == 0
            ref = M @ qdd + h
            if limits.size:
                ref = np.clip(ref, -tau_max, tau_max)
            np.testing.assert_array_equal(tq[0], qdd)
            np.testing.assert_allclose(tq[1], ref, rtol=1e-14, atol=1e-12)
    assert clipped > 5  # the clip was exercised
    bad = qdd.copy()
    bad[3] = np.nan
    assert torque(M, h, bad, tau_max)[1] == codes.NON_FINITE
    with np.errstate(over="ignore"):
        huge = M * 1e308
    assert torque(huge, h, qdd, np.zeros(0))[1] == codes.NON_FINITE  # τ overflows


def test_a_program_given_the_dynamics_writes_the_torque_rows_and_forms_the_torque():
    """``TickProgram.run`` with ``M``, ``h``, ``τ_max`` (eq. 6, 8): the kernel writes the hard
    rows (``M``, ``-τ_max - h``, ``τ_max - h``) and solves what the same program solves with
    those rows written beforehand, to the bit; ``tq`` holds that q̈ and ``τ = M q̈ + h``,
    clipped to ``±τ_max`` (unclipped without limits); a non-finite τ is NON_FINITE."""
    rng = np.random.default_rng(8)
    robot = RobotModel.from_xml()
    n, tau_max = robot.n, robot.limits.tau_max
    K, ws = core.load(), Workspace(n)
    task = FrameTask("ee", kp=400.0, trajectory=Quintic([0.1, 0.0, -0.1], 0.0, 0.5))
    post = PostureTask("posture", kp=100.0)
    robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.zeros(n))
    task.start(robot, 0.0)
    post.start(robot, 0.0)
    blocks = {("task", "ee"): 6, ("task", "posture"): n}
    spec = plain_spec(["ee", "posture"])
    clipped = 0
    for _ in range(20):
        robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), rng.normal(0, 2.0, n))
        progs = [TickProgram([spec], blocks, {}, n, n, "avoidance", 0, 0) for _ in range(2)]
        for prog in progs:
            HierarchicalQP(n, core="reference").kernel_header(out=prog.prm[:PRM_HEADER])
            for _, name, A, lo, hi in prog.views:
                (task if name == "ee" else post).write_rows(robot, 0.2, A, lo, hi)
        given, written = progs
        A, lo, hi = written.hard
        A[:], lo[:], hi[:] = robot.M, -tau_max - robot.h, tau_max - robot.h
        given.hard[0][:] = np.nan  # the kernel writes them
        assert written.run(K, ws) == 0
        assert given.run(K, ws, robot.M, robot.h, tau_max) == 0
        np.testing.assert_array_equal(given.hard[0], robot.M)
        np.testing.assert_array_equal(given.hard[1], -tau_max - robot.h)
        np.testing.assert_array_equal(given.hard[2], tau_max - robot.h)
        np.testing.assert_array_equal(given.tq[0], written.x())
        ref = robot.M @ written.x() + robot.h
        clipped += int(np.any(np.abs(ref) > tau_max * (1 + 1e-9)))
        np.testing.assert_allclose(given.tq[1], np.clip(ref, -tau_max, tau_max), rtol=1e-14,
                                   atol=1e-11)
        assert np.all(np.abs(given.tq[1]) <= tau_max)
    # without limits: no hard rows, τ unclipped
    free = TickProgram([spec], blocks, {}, n, 0, "avoidance", 0, 0)
    HierarchicalQP(n, core="reference").kernel_header(out=free.prm[:PRM_HEADER])
    for _, name, A, lo, hi in free.views:
        (task if name == "ee" else post).write_rows(robot, 0.2, A, lo, hi)
    assert free.run(K, ws, robot.M, robot.h, np.zeros(0)) == 0
    np.testing.assert_allclose(free.tq[1], robot.M @ free.x() + robot.h, rtol=1e-14, atol=1e-11)
    with np.errstate(over="ignore"):
        huge = robot.M * 1e308
    assert free.run(K, ws, huge, robot.h, np.zeros(0)) == codes.NON_FINITE


def test_compiled_split_basis_and_rows_are_the_lapack_ones():
    """The split's basis Q (eq. 21) by the compiled Householder QR of ``J[:, perm]`` against
    LAPACK's (geqrf, orgqr) with the same sign alignment, for 6- and 3-row J, well conditioned,
    nearly singular and singular, continued over a path of J; and the split rows Qᵀ J,
    Qᵀ (lower - J̇q̇) (eq. 22) against numpy."""
    import scipy.linalg

    from hqp_bench.limits.singularity import _complete_q

    RK = core.rows_kernel()
    rng = np.random.default_rng(13)
    for m in (6, 3):
        for scale in (1.0, 1e-5, 0.0):
            J = rng.normal(size=(m, 7))
            J[-1] = J[0] + scale * rng.normal(size=7)  # scale 0: rank m - 1
            perm = scipy.linalg.qr(J, mode="economic", pivoting=True)[2]
            prev_k = prev_r = None
            W = np.empty((m, 8))
            for _ in range(30):  # a path of J: the signs follow the previous tick's
                J = J + 0.02 * rng.normal(size=J.shape)
                Q = np.empty((m, m))
                RK.complete_q(J, perm, np.zeros((0, 0)) if prev_k is None else prev_k, Q, W)
                ref = _complete_q(J[:, perm])
                if prev_r is not None:
                    ref *= np.where(np.einsum("ij,ij->j", ref, prev_r) < 0.0, -1.0, 1.0)
                np.testing.assert_allclose(Q, ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(Q.T @ Q, np.eye(m), rtol=0, atol=1e-13)
                prev_k, prev_r = Q, ref
            lower, jdqd = rng.normal(size=m), rng.normal(size=m)
            A, lo, hi = np.full((m, 7), np.nan), np.full(m, np.nan), np.full(m, np.nan)
            RK.split_rows(Q, J, lower, jdqd, A, lo, hi)
            np.testing.assert_allclose(A, Q.T @ J, rtol=0, atol=1e-13)
            np.testing.assert_allclose(lo, Q.T @ (lower - jdqd), rtol=0, atol=1e-13)
            np.testing.assert_array_equal(lo, hi)


def test_compiled_manipulability_is_the_lapack_one():
    """sqrt(det(J Jᵀ)) by the compiled Cholesky against LAPACK's (scipy), for full-rank,
    nearly singular and rank-deficient J of 3 and 6 rows."""
    from hqp_bench.limits.singularity import manipulability

    RK = core.rows_kernel()
    rng = np.random.default_rng(9)
    for m in (3, 6):
        for scale in (1.0, 1e-4, 0.0):
            for _ in range(10):
                J = rng.normal(size=(m, 7))
                J[-1] = J[0] + scale * rng.normal(size=7)  # scale 0: rank m - 1
                w = manipulability(J, RK)
                w_ref = manipulability(J)
                assert w >= 0.0
                # Hadamard's bound: w <= the product of the row norms. Near rank loss the last
                # pivot cancels: both factorisations are accurate to ε/pivot relative; at exact
                # rank loss the pivot is rounding (w of order sqrt(ε) x the bound, or 0)
                scale_w = float(np.prod(np.linalg.norm(J, axis=1)))
                tol = {1.0: 1e-14, 1e-4: 1e-10, 0.0: 1e-6}[scale] * scale_w
                assert abs(w - w_ref) <= tol, (m, scale, w, w_ref)
    J[1, 2] = np.nan  # not finite: NaN as LAPACK's, not 0 ("singular")
    assert np.isnan(manipulability(J, RK)) and np.isnan(manipulability(J))


def _pair_bounds_at_random_states(built, seed: int, count: int):
    """The obstacle source of a built scenario, its model and data, and its pair bounds at
    ``count`` random configurations (a generator, the robot model updated at each)."""
    from hqp_bench.limits.obstacle import ObstacleAvoidance

    robot = built.robot
    src = next(s for s in built.controller.avoidance if isinstance(s, ObstacleAvoidance))
    m, d = robot.model, robot.data
    rng = np.random.default_rng(seed)

    def states():
        for _ in range(count):
            robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), np.zeros(robot.n))
            yield src._bounds(m, d)[0]

    return src, m, d, states()


def test_compiled_pair_bounds_never_exceed_mujoco_s_distance():
    """The obstacle rows take MuJoCo's exact distance only where the compiled bound says a pair
    can matter: the bound is never above ``mj_geomDistance`` and, for capsules and spheres,
    equal to it (to 1e-9 m)."""
    import mujoco

    src, m, d, states = _pair_bounds_at_random_states(
        build(load_scenario(scenarios_dir() / "obstacle.yaml")), seed=6, count=40)
    assert src.kernel is not None  # the compiled core's controller hands it over
    fromto = np.zeros(6)
    for bound in states:
        for oi, o in enumerate(src.obstacles):
            for li, g in enumerate(src.links):
                exact = mujoco.mj_geomDistance(m, d, int(g), int(o), 10.0, fromto)
                assert bound[oi, li] <= exact
                assert exact - bound[oi, li] < 1e-6 + 1e-9


def test_compiled_pair_order_and_rows_are_the_numpy_ones():
    """The pairs' order (closest bound first, ties in pair order) and each pair's row
    (eqs. 23-24) of the compiled core against numpy: argsort (stable) and the numpy ``_row``."""
    import mujoco

    RK = core.rows_kernel()
    rng = np.random.default_rng(11)
    nl, no = 5, 3

    def bounds(xpos, out, order):  # close_pairs taking no exact distance: no geom is real
        RK.close_pairs(core.mujoco_at, np.zeros(3, dtype=np.int64), np.arange(nl),
                       np.arange(nl, nl + no), np.full(nl + no, 2, dtype=np.int32), 2, 3, gsize,
                       xpos, np.tile(np.eye(3).ravel(), (nl + no, 1)), np.full(nl + no, 0.1),
                       1e-6, out, order, 0.0, 0.0, 0, np.zeros(nl * no), np.zeros((nl * no, 6)))

    gsize = np.zeros((nl + no, 3))
    gsize[:, 0] = 0.1
    for _ in range(30):  # synthetic spheres, many ties (positions on a coarse grid)
        xpos = rng.integers(-2, 3, size=(nl + no, 3)).astype(float)
        out, order = np.zeros((no, nl)), np.zeros(no * nl, dtype=np.int64)
        bounds(xpos, out, order)
        np.testing.assert_array_equal(order, np.argsort(out.ravel(), kind="stable"))
    # a state that is not finite: the NaN bounds come first (looked at exactly, never skipped)
    xpos[[1, 6]] = np.nan
    bounds(xpos, out, order)
    key = np.where(np.isnan(out.ravel()), -np.inf, out.ravel())
    assert np.isnan(out).sum() == no + nl - 1
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    built = build(load_scenario(scenarios_dir() / "obstacle.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=12, count=20)
    robot = built.robot
    fromto = np.zeros(6)
    for _ in states:
        bound, order = src._bounds(m, d)
        np.testing.assert_array_equal(order, np.argsort(bound.ravel(), kind="stable"))
        qd = rng.normal(0, 1.0, robot.n)
        for g, o, _key in src._pairs[:6]:
            mujoco.mj_geomDistance(m, d, g, o, 10.0, fromto)
            body = int(m.geom_bodyid[g])
            for ft in (fromto, np.concatenate([fromto[:3], fromto[:3]])):  # apart, touching
                J, dd, jq = src._row(robot, body, ft, d.geom_xpos[g], d.geom_xpos[o], qd)
                jac, jacdot = src._jac.copy(), src._jacdot.copy()  # the kernel's mj_jac, mj_jacDot
                src.kernel, kernel = None, src.kernel
                J0, dd0, jq0 = src._row(robot, body, ft, d.geom_xpos[g], d.geom_xpos[o], qd)
                src.kernel = kernel
                np.testing.assert_array_equal(jac, src._jac)
                np.testing.assert_array_equal(jacdot, src._jacdot)
                np.testing.assert_allclose(J, J0, rtol=0, atol=1e-13)
                assert abs(dd - dd0) < 1e-12 and abs(jq - jq0) < 1e-12


def test_compiled_close_pairs_are_the_bindings_distances():
    """The pairs whose exact distance the compiled core takes (``close_pairs``: the bounds, then
    ``mj_geomDistance`` called from the kernel) are those the Python loop takes after the
    compiled bounds, with the same distances and witness points to the bit, over random states
    and reaches (some cutting the loop short, some taking all)."""
    built = build(load_scenario(scenarios_dir() / "obstacle.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=13, count=30)
    rng = np.random.default_rng(14)
    RK = src.kernel
    assert RK is not None
    cut = 0
    for _ in states:
        for distmax, row_reach in ((0.26, 0.205), (rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.3)),
                                   (10.0, 10.0)):
            k, dmin = RK.close_pairs(core.mujoco_at, built.robot.handles, src.links,
                                     src.obstacles, *src._geom_arrays(m, d), 1e-6, src._bound,
                                     src._order, distmax, row_reach, src._bound.size,
                                     src._pair_dist, src._pair_fromto)
            order = src._order.copy()
            dist, ft = src._pair_dist[:k].copy(), src._pair_fromto[:k].copy()
            src._pair_dist[:] = src._pair_fromto[:] = np.nan
            # the Python loop through the bindings, given the same bounds and order
            assert (k, dmin) == src._exact_distances(m, d, src._bound, order, distmax, row_reach)
            assert dmin == (dist.min() if k else np.inf)
            np.testing.assert_array_equal(dist, src._pair_dist[:k])
            np.testing.assert_array_equal(ft, src._pair_fromto[:k])
            cut += k < order.size
    assert 0 < cut < 90  # both ways of ending the loop were seen


def test_pair_bounds_of_other_geoms_are_those_of_their_bounding_spheres():
    """A box obstacle (no exact bound): the bounding-sphere branch, still a lower bound."""
    import mujoco

    from hqp_bench.scenario import parse_scenario

    text = (scenarios_dir() / "obstacle.yaml").read_text().replace(
        "obstacles:\n", "obstacles:\n  - {name: crate, type: box, pos: [-0.5, -0.5, 0.2], "
        "size: [0.05, 0.08, 0.1]}\n", 1)
    src, m, d, states = _pair_bounds_at_random_states(build(parse_scenario(text, "box.yaml")),
                                                      seed=9, count=20)
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "crate")
    oi = src.obstacles.tolist().index(box)
    fromto = np.zeros(6)
    for bound in states:
        for li, g in enumerate(src.links):
            exact = mujoco.mj_geomDistance(m, d, int(g), box, 10.0, fromto)
            sphere = (np.linalg.norm(d.geom_xpos[g] - d.geom_xpos[box]) - m.geom_rbound[g]
                      - m.geom_rbound[box])
            assert bound[oi, li] <= exact
            assert abs(bound[oi, li] - (sphere - 1e-6)) < 1e-12


def test_an_obstacle_other_than_spheres_and_capsules_keeps_its_distances_on_the_bindings():
    """A box (its distance is MuJoCo's convex collision, which allocates from the arena): the
    compiled core takes only the bounds, the exact distances go through the bindings, and the
    rows are those of the source without the compiled core."""
    from hqp_bench.scenario import parse_scenario

    text = (scenarios_dir() / "obstacle.yaml").read_text().replace(
        "obstacles:\n", "obstacles:\n  - {name: crate, type: box, pos: [0.3, -0.2, 0.6], "
        "size: [0.05, 0.08, 0.1]}\n", 1)
    built = build(parse_scenario(text, "box.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=10, count=25)
    assert src.kernel is not None and not src._primitive
    seen = 0
    for _ in states:
        rows = src.rows(built.robot, 0.0)
        dmin = src.min_distance
        src.kernel, kernel = None, src.kernel
        try:
            ref = src.rows(built.robot, 0.0)
        finally:
            src.kernel = kernel
        assert [r.key for r in rows] == [r.key for r in ref] and src.min_distance == dmin
        for r, r0 in zip(rows, ref):
            np.testing.assert_allclose(r.J, r0.J, rtol=0, atol=1e-13)
            assert abs(r.lower - r0.lower) < 1e-9 and r.beta == r0.beta
        seen += len(rows)
    assert seen  # some states had rows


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


def test_gains_changed_after_construction_reach_the_compiled_rows():
    robot = RobotModel.from_xml()
    robot.update(np.array([0, -0.3, 0, -2.0, 0, 1.8, 0.8]), np.full(robot.n, 0.2))
    for task in (FrameTask("ee", trajectory=Quintic([0.1, 0, 0], 0.0, 1.0)),
                 JointTask("j", joints=[1, 3], trajectory=Quintic([0.2, 0.1], 0.0, 1.0))):
        task.start(robot, 0.0)
        task.kp = 123.0  # assigned
        task.kd[0] = 7.0  # written in place
        _compare_rows(task, robot, 0.4)
        with pytest.raises(ValueError, match="kp"):
            task.kp = -1.0
    with pytest.raises(ValueError, match="target must be 2 joint positions"):
        JointTask("j", joints=[1, 3]).set_target(np.zeros(1))
