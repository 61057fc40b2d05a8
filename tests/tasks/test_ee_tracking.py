"""A task declares that it tracks a site target by the TracksSiteTarget mixin (not by having an
attribute of that name): the trace records the target of the task it is given as ee_task, and a
scenario's EE diagnostics follow its first full-pose task."""

from __future__ import annotations

import numpy as np

from hqp_bench.control.controller import Controller
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.runs.sim import run
from hqp_bench.scenario.build import build
from hqp_bench.scenario.loading import load_scenario, resolve_scenario
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.tasks.base import TracksSiteTarget
from hqp_bench.tasks.position import PositionTask
from hqp_bench.trajectory import Quintic

TICKS = 40


class _LooksLikeTracking(PostureTask):
    """Has a ``target_pos`` but does not declare tracking: the trace must not read it."""

    target_pos = np.full(3, 7.0)


def _trace(task, *others):
    robot = RobotModel.from_xml()
    ctrl = Controller(robot, [task, *others], [task.name, *(o.name for o in others)])
    return run(MujocoPlant(), ctrl, TICKS * 0.0005, ee_task=task.name), task


def test_a_position_task_target_is_recorded_without_an_orientation():
    tr, task = _trace(PositionTask("reach", trajectory=Quintic((0.05, 0.0, 0.0), 0.0, 0.01)),
                      PostureTask("posture"))
    assert isinstance(task, TracksSiteTarget) and not task.pose_target
    np.testing.assert_array_equal(tr.ee_target[-1], task.target_pos)
    assert np.isnan(tr.ee_target_quat).all()  # no held orientation


def test_a_frame_task_records_its_held_orientation():
    tr, task = _trace(FrameTask("ee"), PostureTask("posture"))
    assert task.pose_target and task.target_rotation is task.R_ref
    assert np.isfinite(tr.ee_target_quat).all()


def test_an_undeclared_target_attribute_is_not_read():
    tr, _ = _trace(_LooksLikeTracking("posture"))
    assert np.isnan(tr.ee_target).all()


def test_a_scenario_follows_its_first_pose_task():
    b = build(load_scenario(resolve_scenario("swap3")))
    assert b.ee_task == "T2"  # T1 posture, T2 the end-effector pose, T3 joints
