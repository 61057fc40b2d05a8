"""Transition requests on the controller, in closed loop on the simulated arm."""

import numpy as np
import pytest

from hqp_bench.control.controller import Controller
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.runs.sim import run
from hqp_bench.tasks import FrameTask, JointTask, PostureTask
from hqp_bench.trajectory import Quintic


def make(stack=("ee", "fold", "posture")):
    robot = RobotModel.from_xml()
    plant = MujocoPlant()
    tasks = [
        FrameTask("ee", kp=400.0),
        JointTask("fold", joints=[0, 3], kp=100.0, trajectory=Quintic([0.4, -0.4], 0.0, 1.0)),
        PostureTask("posture", kp=100.0),
        JointTask("wrist", joints=[5, 6], kp=100.0, trajectory=Quintic([0.3, 0.3], 0.0, 1.0)),
    ]
    return plant, Controller(robot, tasks, list(stack))


def max_dtau(trace):
    return float(np.abs(np.diff(trace.tau, axis=0)).max())


@pytest.fixture(scope="module")
def swap_runs():
    out = {}
    for strategy in ("continuous", "abrupt", "interpolate"):
        plant, ctrl = make()
        ctrl.swap("ee", "fold", start=1.0, duration=1.0, strategy=strategy)
        out[strategy] = run(plant, ctrl, 2.5, ee_task="ee")
    return out


def test_continuous_swap_is_ten_times_smoother_than_abrupt(swap_runs):
    c, a = max_dtau(swap_runs["continuous"]), max_dtau(swap_runs["abrupt"])
    print(f"\nlargest per-tick torque change: continuous {c:.4f} Nm, abrupt {a:.4f} Nm, "
          f"ratio {a / c:.1f}")
    assert a >= 10.0 * c
    for tr in swap_runs.values():
        assert np.all(tr.status == 0) and not tr.error


def test_swap_restructures_the_stack_when_beta_ends(swap_runs):
    tr = swap_runs["continuous"]
    kinds = [(e.kind, round(e.t, 3)) for e in tr.events]
    assert ("transition_start", 1.0) in kinds or ("transition_start", 1.001) in kinds
    end = [e.t for e in tr.events if e.kind == "transition_end"]
    assert len(end) == 1 and end[0] == pytest.approx(2.0, abs=1e-3)
    stacks = [tr.stacks[i] for i in tr.stack_id]
    assert stacks[0] == ("ee", "fold", "posture")
    assert stacks[-1] == ("fold", "ee", "posture")
    # during the transition the cascades of eq. 17 were solved (more QPs than a plain tick)
    assert tr.n_qp.max() > tr.n_qp[0]
    # the abrupt run switched on one tick
    ab = swap_runs["abrupt"]
    assert [e.t for e in ab.events if e.kind == "transition_start"] == \
           [e.t for e in ab.events if e.kind == "transition_end"]


def test_betas_follow_the_profile(swap_runs):
    tr = swap_runs["continuous"]
    b_fold = tr.column("fold")
    b_ee = tr.column("ee")
    mid = np.searchsorted(tr.t, 1.5)
    assert b_fold[mid] == pytest.approx(0.5, abs=0.01)  # fold moves up: arrives
    assert b_ee[mid] == pytest.approx(0.5, abs=0.01)  # ee moves down: departs
    assert np.all(np.diff(b_fold[(tr.t > 1.0) & (tr.t < 2.0)]) >= 0)


def test_queued_requests_run_one_after_another():
    plant, ctrl = make()
    ctrl.swap("ee", "fold", start=0.2, duration=0.3)
    ctrl.insert("wrist", 1, start=0.3, duration=0.2)  # arrives while the swap runs: queued
    assert ctrl.planned_stack == ("fold", "wrist", "ee", "posture")
    tr = run(plant, ctrl, 1.0, ee_task="ee")
    starts = [e.t for e in tr.events if e.kind == "transition_start"]
    ends = [e.t for e in tr.events if e.kind == "transition_end"]
    assert len(starts) == 2 and starts[1] >= ends[0]
    assert tr.stacks[tr.stack_id[-1]] == ("fold", "wrist", "ee", "posture")
    assert max_dtau(tr) < 1.0


def test_invalid_requests_leave_the_stack_untouched():
    plant, ctrl = make()
    before = ctrl.planned_stack
    with pytest.raises(ValueError, match="unknown task"):
        ctrl.request(["ee", "ghost"], 0.0, 1.0)
    with pytest.raises(ValueError, match="already in the stack"):
        ctrl.insert("ee", 0, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"level: must be 0\.\.3 \(got 9\)"):
        ctrl.insert("wrist", 9, 0.0, 1.0)
    with pytest.raises(ValueError, match="not in the stack"):
        ctrl.remove("wrist", 0.0, 1.0)
    with pytest.raises(ValueError, match="unknown strategy"):
        ctrl.swap("ee", "fold", 0.0, 1.0, strategy="teleport")
    with pytest.raises(ValueError, match="profile"):
        ctrl.swap("ee", "fold", 0.0, 1.0, profile="linear")
    with pytest.raises(ValueError, match="already planned"):
        ctrl.request(list(before), 0.0, 1.0)
    assert ctrl.planned_stack == before and not ctrl.in_transition


def test_insert_and_remove_in_closed_loop_are_smooth():
    plant, ctrl = make(("ee", "posture"))
    ctrl.insert("fold", 1, start=0.2, duration=0.5)
    ctrl.remove("fold", start=1.0, duration=0.5)
    tr = run(plant, ctrl, 1.8, ee_task="ee")
    kinds = [e.kind for e in tr.events]
    assert kinds.count("task_inserted") == 1 and kinds.count("task_removed") == 1
    assert tr.stacks[tr.stack_id[-1]] == ("ee", "posture")
    assert max_dtau(tr) < 0.5
    plant, ctrl = make(("ee", "posture"))
    ctrl.insert("fold", 1, start=0.2, duration=0.5, strategy="abrupt")
    ab = run(plant, ctrl, 0.6, ee_task="ee")
    assert max_dtau(ab) > 10 * max_dtau(tr)
