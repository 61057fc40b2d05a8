"""The compiled tick's row assembly (``hqp_bench.transition.program``'s kernels) against numpy.

The tasks' rows (rotation log, trajectories the kernel evaluates, subclasses it samples, gains
changed after construction), the torque ``τ = M q̈ + h``, the singular split's basis and the
manipulability, each against the tasks' numpy ``rows`` or LAPACK. The cascades and the
checked path are in ``test_program.py``, the obstacle pair bounds in ``test_program_pairs.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hqp_bench.kernels import build as core
from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels import codes
from hqp_bench.kernels.codes import PRM_HEADER
from hqp_bench.kernels.workspace import Workspace
from hqp_bench.qp.hqp import HierarchicalQP
from hqp_bench.tasks import FrameTask, JointTask, PostureTask
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.trajectory import Ellipse, Hold, Quintic, ellipse_phase, quintic_scaling
from hqp_bench.transition.program import TickProgram
from hqp_bench.transition.specs import plain_spec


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
