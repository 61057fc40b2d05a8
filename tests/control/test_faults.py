"""Run-time faults: NaN measurements, failing solver, stop-cleanly; never a non-finite torque."""

import numpy as np
import pytest

from hqp_bench.control.controller import Controller, ControllerFault
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.qp.hqp import HQPStatus
from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.runs.sim import run
from hqp_bench.transition.program import TickProgram
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.trajectory import Quintic


# These tests are about the controller's fallback, so the drives' reflexes are off: the
# recovery from the fallback steps the torque by 1.3 Nm in a tick (2,600 Nm/s), which trips
# the Panda's torque-rate reflex (test_recovery_step_trips_the_torque_rate_reflex).
NO_REFLEXES = PANDA_LIMITS.with_changes(reflexes=())


class FaultyPlant(MujocoPlant):
    """Reports NaN joint positions during [t0, t1)."""

    def __init__(self, t0, t1, **kw):
        kw.setdefault("drives", NO_REFLEXES)
        super().__init__(**kw)
        self.window = (t0, t1)

    def read(self):
        st = super().read()
        if self.window[0] <= st.t < self.window[1]:
            q = st.q.copy()
            q[2] = np.nan
            return type(st)(st.t, q, st.qd)
        return st


def make(plant, on_fault="continue"):
    robot = RobotModel.from_xml()
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.1, 0.0, 0.0], 0.0, 1.0))
    post = PostureTask("posture", kp=100.0)
    return Controller(robot, [ee, post], ["ee", "posture"], on_fault=on_fault)


def break_solver(ctrl, t0, t1, monkeypatch):
    """Every cascade fails while the controller's clock is in [t0, t1)."""
    hqp = ctrl.hqp
    orig = hqp.push

    def push(state, lvl, slot=""):
        st = orig(state, lvl, slot)
        if t0 <= ctrl._t < t1:
            st = st.copy().failed(HQPStatus.MAX_ITER, 0, "injected failure")
        return st

    hqp.push = push
    if hqp.core == "compiled":
        # a tick's cascades in one kernel call (a tick program) hand the tick to the reference
        # core (as when the kernel cannot settle a level), whose push then fails
        run_program = TickProgram.run

        def run_tick(prog, kernel, workspace, *dynamics):
            status = run_program(prog, kernel, workspace, *dynamics)
            return 11 if t0 <= ctrl._t < t1 else status  # UNSETTLED

        monkeypatch.setattr(TickProgram, "run", run_tick)


def test_nan_measurement_falls_back_and_recovers():
    plant = FaultyPlant(0.49975, 0.52475)  # 50 ticks of NaN (windows centred between ticks)
    ctrl = make(plant)
    tr = run(plant, ctrl, 2.0, ee_task="ee")
    assert np.all(np.isfinite(tr.tau)) and not tr.error
    assert tr.fallback.sum() == 50
    kinds = [e.kind for e in tr.events]
    assert "fallback" in kinds and "recovered" in kinds
    fb = next(e for e in tr.events if e.kind == "fallback")
    assert "joint3" in fb.detail
    err = np.linalg.norm(tr.ee_pos[-1] - tr.ee_target[-1])
    assert err < 1e-3  # tracking recovers


def test_recovery_step_trips_the_torque_rate_reflex():
    """With the Panda's reflexes the same NaN window powers the arm off when the controller
    recovers: the fallback holds a decaying torque, the recovered HQP torque differs from it
    by more than 0.5 Nm (a known limit of the fallback, docs/plant.md)."""
    plant = FaultyPlant(0.49975, 0.52475, drives=PANDA_LIMITS)
    tr = run(plant, make(plant), 0.6, ee_task="ee")
    recovered = next(e.t for e in tr.events if e.kind == "recovered")
    assert plant.powered_off and plant.drives.reflex.kind == "torque_rate"
    assert plant.drives.reflex.t == pytest.approx(recovered)


def test_failed_solver_for_50_ticks_decays_to_gravity_and_recovers(monkeypatch):
    plant = MujocoPlant(drives=NO_REFLEXES)
    ctrl = make(plant)
    break_solver(ctrl, 0.49975, 0.52475, monkeypatch)
    tr = run(plant, ctrl, 2.0, ee_task="ee")
    assert np.all(np.isfinite(tr.tau))
    assert tr.fallback.sum() == 50
    i = np.flatnonzero(tr.fallback)
    # the fallback starts from the last good torque: no jump on its first tick
    assert np.abs(tr.tau[i[0]] - tr.tau[i[0] - 1]).max() < 1.0
    assert np.linalg.norm(tr.ee_pos[-1] - tr.ee_target[-1]) < 1e-3
    assert [e.kind for e in tr.events].count("fallback") == 1


def test_stop_on_fault_ends_the_run_cleanly(monkeypatch):
    plant = MujocoPlant()
    ctrl = make(plant, on_fault="stop")
    break_solver(ctrl, 0.25, 1.0, monkeypatch)
    tr = run(plant, ctrl, 1.0, ee_task="ee")
    assert "ControllerFault" in tr.error and "injected failure" in tr.error
    assert tr.n_ticks == 500 and np.all(np.isfinite(tr.tau))
    with pytest.raises(ValueError, match="on_fault"):
        make(plant, on_fault="panic")


def test_controller_rejects_wrong_state_shapes():
    ctrl = make(MujocoPlant())
    with pytest.raises(ValueError, match="7 positions"):
        ctrl.step(0.0, np.zeros(6), np.zeros(7))
    assert isinstance(ControllerFault("x"), RuntimeError)


def test_on_fault_comes_from_the_scenario():
    from hqp_bench.scenario.build import build
    from hqp_bench.scenario.errors import ScenarioError
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario("joint_limit"), ["controller.on_fault=stop"])
    assert build(sc).controller.on_fault == "stop"
    with pytest.raises(ScenarioError, match="on_fault"):
        load_scenario(resolve_scenario("joint_limit"), ["controller.on_fault=explode"])


def test_exception_in_a_task_keeps_a_readable_recording(tmp_path, monkeypatch):
    """A task that raises mid-run: the run stops, the error names it, the MCAP stays readable."""
    from hqp_bench.io.record import load
    from hqp_bench.runs.runner import run_scenario
    from hqp_bench.tasks.frame import FrameTask as FT

    orig = FT.rows

    def rows(self, robot, t):
        if t >= 1.2:
            raise RuntimeError("task exploded")
        return orig(self, robot, t)

    orig_write = FT.write_rows

    def write_rows(self, robot, t, *views):  # the compiled core's way to the same rows
        if t >= 1.2:
            raise RuntimeError("task exploded")
        return orig_write(self, robot, t, *views)

    monkeypatch.setattr(FT, "rows", rows)
    monkeypatch.setattr(FT, "write_rows", write_rows)
    res = run_scenario("joint_limit", out=tmp_path, duration=2.0)
    assert "task exploded" in res.trace.error
    assert 2390 <= res.trace.n_ticks <= 2410
    tr = load(res.path)
    assert tr.n_ticks == res.trace.n_ticks and "task exploded" in tr.error


@pytest.mark.parametrize("core", ["compiled", "reference"])
def test_a_torque_that_is_not_finite_falls_back(core, monkeypatch):
    """A model whose inertia makes τ = M q̈ + h infinite for 20 ticks (without torque limits,
    so that M is in no row): the compiled tick (its kernel forms τ, status NON_FINITE) and the
    reference path alike fall back with "non-finite solution", then recover; the torque
    applied is always finite."""
    plant = MujocoPlant()
    robot = RobotModel.from_xml()
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.1, 0.0, 0.0], 0.0, 1.0))
    ctrl = Controller(robot, [ee, PostureTask("posture", kp=100.0)], ["ee", "posture"],
                      core=core, torque_limits=False)
    update, step, inside = robot.update, ctrl.step, [False]

    def infinite_inertia(q, qd):
        updated = update(q, qd)
        if inside[0]:
            robot._M *= np.inf
        return updated

    def step_(t, q, qd):  # the ticks of [0.3, 0.31)
        inside[0] = 0.29975 <= t < 0.30975
        return step(t, q, qd)

    monkeypatch.setattr(robot, "update", infinite_inertia)
    monkeypatch.setattr(ctrl, "step", step_)
    with np.errstate(invalid="ignore", over="ignore"):  # numpy's τ of the reference path
        tr = run(plant, ctrl, 0.6, ee_task="ee")
    assert not tr.error and np.all(np.isfinite(tr.tau))
    assert tr.fallback.sum() == 20
    events = [e for e in tr.events if e.kind in ("fallback", "recovered")]
    assert [e.kind for e in events] == ["fallback", "recovered"]
    assert events[0].detail == "non-finite solution"
