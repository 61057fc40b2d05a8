"""Closed-loop behaviour of the strict HQP controller on the simulated arm."""

import numpy as np
import pytest

from hqp_bench.control.controller import Controller
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.runs.sim import run
from hqp_bench.tasks import FrameTask, JointTask, PostureTask
from hqp_bench.trajectory import Quintic


def reach(posture_offset=None, duration=2.0, offset=(0.1, 0.0, 0.0)):
    robot = RobotModel.from_xml()
    plant = MujocoPlant()
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic(offset, 0.0, 1.0))
    post = PostureTask("posture", kp=100.0)
    ctrl = Controller(robot, [ee, post], ["ee", "posture"])
    if posture_offset is not None:
        q0 = plant.read().q
        post.set_target(q0 + np.asarray(posture_offset))
    return run(plant, ctrl, duration, ee_task="ee"), plant


def test_two_task_reach_hits_target():
    tr, plant = reach()
    start = tr.ee_pos[0]
    goal = start + np.array([0.1, 0.0, 0.0])
    assert np.linalg.norm(tr.ee_pos[-1] - goal) <= 1e-3
    assert np.all(np.abs(tr.tau) <= plant.tau_max + 1e-9)
    assert not tr.saturated.any()
    assert np.all(tr.status == 0)
    assert tr.n_qp.min() >= 1


def test_posture_target_does_not_change_ee_motion():
    a, _ = reach()
    b, _ = reach(posture_offset=[0.3, 0.0, -0.3, 0.2, 0.3, 0.0, 0.4])
    # the posture task acts in the null space of the EE task: the joint motion differs...
    assert np.abs(a.q - b.q).max() > 1e-2
    # ...the end-effector motion does not. What remains (a few µm) is the plant's discrete
    # time integration (implicit damping at 0.5 ms), not the controller: the commanded q̈ of
    # the two runs give identical EE accelerations.
    np.testing.assert_allclose(a.ee_pos, b.ee_pos, atol=2e-5)


def test_joint_subset_task_tracks_its_joints():
    robot = RobotModel.from_xml()
    plant = MujocoPlant()
    fold = JointTask("fold", joints=[0, 3], kp=200.0, trajectory=Quintic([0.3, -0.3], 0.0, 1.0))
    post = PostureTask("posture", kp=100.0)
    ctrl = Controller(robot, [fold, post], ["fold", "posture"])
    q0 = plant.read().q.copy()
    tr = run(plant, ctrl, 1.5)
    np.testing.assert_allclose(tr.q[-1, [0, 3]], q0[[0, 3]] + [0.3, -0.3], atol=1e-3)
    # other joints held by the posture task
    np.testing.assert_allclose(tr.q[-1, [1, 2, 4, 5, 6]], q0[[1, 2, 4, 5, 6]], atol=5e-2)


def test_torque_limits_are_hard_rows():
    """An aggressive reach would need more torque than the drives have: τ stays inside."""
    robot = RobotModel.from_xml()
    plant = MujocoPlant()
    ee = FrameTask("ee", kp=3000.0, trajectory=Quintic([0.3, 0.0, -0.2], 0.0, 0.15))
    post = PostureTask("posture", kp=100.0)
    ctrl = Controller(robot, [ee, post], ["ee", "posture"])
    tr = run(plant, ctrl, 0.4, ee_task="ee")
    assert np.all(tr.status == 0)
    assert np.all(np.abs(tr.tau) <= plant.tau_max * (1 + 1e-6))
    # the limits were actually reached on some ticks (otherwise this test shows nothing)
    assert np.any(np.abs(tr.tau) >= plant.tau_max * 0.999)


def test_controller_rejects_bad_stacks():
    robot = RobotModel.from_xml()
    post = PostureTask("posture")
    with pytest.raises(ValueError, match="unknown task"):
        Controller(robot, [post], ["posture", "ghost"])
    with pytest.raises(ValueError, match="twice"):
        Controller(robot, [post], ["posture", "posture"])
    with pytest.raises(ValueError, match="empty"):
        Controller(robot, [post], [])


def test_rotation_log_matches_scipy_including_near_pi():
    from scipy.spatial.transform import Rotation

    from hqp_bench.tasks.frame import rotation_log

    rng = np.random.default_rng(0)
    for angle in list(rng.uniform(0, np.pi - 1e-3, 200)) + [0.0, 1e-8, np.pi - 1e-5]:
        axis = rng.normal(size=3)
        rv = axis / np.linalg.norm(axis) * angle
        # within 1e-4 rad of π the axis comes from the symmetric part: accurate to O(π - θ)
        tol = 1e-6 if np.pi - angle > 1e-4 else 1e-4
        np.testing.assert_allclose(rotation_log(Rotation.from_rotvec(rv).as_matrix()), rv,
                                   atol=tol)


def test_run_freezes_the_collector_only_while_it_runs_and_without_a_diagnostics_site():
    """The loop moves existing objects out of the collector's reach for its duration and gives
    them back afterwards; a model without the EE diagnostics site runs with NaN in those
    columns instead of failing."""
    import gc

    robot = RobotModel.from_xml()
    controller = Controller(robot, [PostureTask("posture", kp=100.0)], ["posture"])
    frozen_during = []

    class FreezeProbe:  # a listener: called between ticks while the loop runs
        def start(self, trace):
            pass

        def rows(self, trace, start, stop):
            frozen_during.append(gc.get_freeze_count())

        def close(self, trace, interrupted, error):
            pass

    before = gc.get_freeze_count()
    trace = run(MujocoPlant(), controller, 0.01, ee_site="no_such_site",
                listeners=[FreezeProbe()], progress_every=5)
    assert trace.error in (None, "") and trace.n_ticks == 20
    assert before == 0 and gc.get_freeze_count() == 0
    assert frozen_during and all(n > 0 for n in frozen_during)
    assert np.isnan(trace.ee_pos).all() and np.isnan(trace.ee_quat).all()
