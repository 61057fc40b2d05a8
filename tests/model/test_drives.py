"""The plant's drives (hqp_bench.model.drives): the CiA 402-like state machine, the reflexes
(a torque-rate step or an over-speed powers the arm off and brakes it), the events through
MCAP and back, the report's fields and the ``drives:`` scenario key's checks."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from hqp_bench.cli.app import main
from hqp_bench.signals.events import Event
from hqp_bench.io.record import load
from hqp_bench.model.drives import (
    DriveLimits, Drives, DriveState, DriveStateError, DriveStateMachine, Reflex, first_reflex,
    powered_off_at,
)
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import DEFAULT_MODEL, load_model
from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.runs import metrics
from hqp_bench.runs.runner import run_scenario
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import load_scenario, resolve_scenario

DT = 0.0005
JOINTS = [f"joint{i + 1}" for i in range(7)]


# ------------------------------------------------------------------ the state machine


def test_state_machine_follows_operation_enabled_fault_powered_off():
    m = DriveStateMachine()
    assert m.state is DriveState.SWITCHED_ON
    for action in ("trip", "power_off", "fault_reset"):  # nothing but enable from switched on
        with pytest.raises(DriveStateError, match="switched_on"):
            getattr(m, action)()
    m.enable()
    assert m.state is DriveState.OPERATION_ENABLED
    with pytest.raises(DriveStateError):
        m.power_off()  # power off only as the fault reaction
    m.trip()
    assert m.state is DriveState.FAULT
    with pytest.raises(DriveStateError):
        m.enable()  # a faulted drive does not resume
    m.power_off()
    assert m.state is DriveState.POWERED_OFF
    with pytest.raises(DriveStateError):
        m.trip()
    m.fault_reset()
    assert m.state is DriveState.SWITCHED_ON


# ------------------------------------------------------------------ the drives alone


def _drives(**changes) -> Drives:
    return Drives(PANDA_LIMITS.with_changes(**changes), JOINTS, DT)


def test_torque_rate_reflex_names_joint_value_and_limit():
    d = _drives()
    z = np.zeros(7)
    tau = np.array([0.0, 30.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    assert d.command(0.0, tau, z, z)  # the first command enables: no previous one
    assert d.state is DriveState.OPERATION_ENABLED
    step = tau.copy()
    step[3] += 0.4  # 0.4 Nm in a tick = 800 Nm/s: under the 1,000 Nm/s limit
    assert d.command(DT, step, z, z)
    step2 = step.copy()
    step2[5] += 0.6  # 1,200 Nm/s on joint 6
    assert not d.command(2 * DT, step2, z, z)
    assert d.state is DriveState.FAULT
    rx = d.reflex
    assert (rx.kind, rx.joint, rx.t) == ("torque_rate", "joint6", 2 * DT)
    assert rx.value == pytest.approx(1200.0) and rx.limit == 1000.0 and rx.unit == "Nm/s"
    assert not d.command(3 * DT, step2, z, z)  # refused from then on
    d.power_off(3 * DT)
    assert d.state is DriveState.POWERED_OFF and d.powered_off_at == 3 * DT
    assert [e.kind for e in d.events] == ["reflex", "powered_off"]
    assert first_reflex(d.events) == rx and powered_off_at(d.events) == 3 * DT


def test_velocity_acceleration_and_jerk_reflexes_and_reflexes_off():
    z = np.zeros(7)
    fast = np.array([0, 0, 0, 0, 2.7, 0, 0])  # joint 5: 2.7 > 2.61 rad/s
    d = _drives()
    d.command(0.0, z, z, z)
    assert not d.command(DT, z, fast, z) and d.reflex.kind == "velocity"
    assert d.reflex.joint == "joint5" and d.reflex.limit == 2.61
    off = _drives(reflexes=())
    off.command(0.0, z, z, z)
    assert off.command(DT, np.full(7, 50.0), fast, z) and off.reflex is None
    acc = _drives(reflexes=["acceleration"])
    acc.command(0.0, z, z, z)
    qdd = np.array([0, 8.0, 0, 0, 0, 0, 0])  # joint 2: 8 > 7.5 rad/s²
    assert not acc.command(DT, z, z, qdd) and (acc.reflex.kind, acc.reflex.joint) == (
        "acceleration", "joint2")
    jerk = _drives(reflexes=["jerk"])
    jerk.command(0.0, z, z, z)
    assert jerk.command(DT, z, z, z)
    qdd = np.array([0, 0, 0, 0, 0, 0, 6.0])  # 6 rad/s² in a tick: 12,000 > 10,000 rad/s³
    assert not jerk.command(2 * DT, z, z, qdd)
    assert jerk.reflex.kind == "jerk" and jerk.reflex.value == pytest.approx(12000.0)


def test_limits_are_checked():
    with pytest.raises(ValueError, match="torque_rate needs 7"):
        PANDA_LIMITS.with_changes(torque_rate=[1.0, 2.0])
    with pytest.raises(ValueError, match="needs velocity limits"):
        DriveLimits(torque=(1.0,), reflexes=("velocity",))
    with pytest.raises(ValueError, match="unknown reflex"):
        DriveLimits(torque=(1.0,), reflexes=("speed",))


def test_reflex_event_text_reads_back():
    rx = Reflex(6.0005, "torque_rate", "joint4", 71954.0705, 1000.0)
    ev = rx.event()
    assert ev.kind == "reflex" and Reflex.from_event(ev) == rx
    with pytest.raises(ValueError, match="not a reflex"):
        Reflex.from_event(Event(0.0, "reflex", "something else"))


# ------------------------------------------------------------------ the plant brakes


def test_a_torque_step_trips_the_reflex_and_brakes_the_arm():
    m = load_model(DEFAULT_MODEL)
    qd0 = np.array([0.8, -0.6, 0.8, 0.7, -1.0, 1.0, -1.0])
    p = MujocoPlant(m, qd0=qd0)
    tau = np.zeros(7)
    data = mujoco.MjData(m)
    data.qpos[:], data.qvel[:] = p.data.qpos, p.data.qvel
    mujoco.mj_inverse(m, data)  # gravity and the rest: the torque that holds the motion
    hold = data.qfrc_inverse.copy()
    for _ in range(10):
        p.write(hold)
        p.step()
    assert not p.powered_off and p.drives.reflex is None
    speed0 = np.abs(p.data.qvel).max()
    tau = hold.copy()
    tau[1] += 5.0  # 5 Nm in one tick: 10,000 Nm/s on joint 2
    p.write(tau)
    assert not p.applied.any() and p.drives.state is DriveState.FAULT
    p.step()
    assert p.powered_off and p.drives.reflex.joint == "joint2"
    assert p.drives.powered_off_at == pytest.approx(10 * DT)
    speeds = []
    for _ in range(400):  # 0.2 s braked: commands are ignored
        p.write(hold)
        assert not p.applied.any()
        p.step()
        speeds.append(np.abs(p.data.qvel).max())
    assert speeds[40] < 0.5 * speed0 and speeds[-1] < 1e-3, (speed0, speeds[40], speeds[-1])
    assert m.dof_frictionloss.max() == 0.0  # the caller's model is left as it was


def test_a_plant_without_a_robot_only_saturates():
    xml = """<mujoco><option timestep="0.0005"/><worldbody><body><joint name="j" type="hinge"/>
             <geom size="0.1" mass="1"/></body></worldbody><actuator><motor joint="j"
             ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>"""
    p = MujocoPlant(mujoco.MjModel.from_xml_string(xml))
    assert p.robot is None and p.drives.limits.reflexes == ()
    p.write(np.zeros(1))
    p.write(np.array([5.0]))
    assert p.applied[0] == 1.0 and p.saturated[0] and not p.powered_off


# ------------------------------------------------------------------ runs, MCAP, report


def test_reflex_is_recorded_loaded_back_and_reported(tmp_path, capsys):
    out = tmp_path / "rx.mcap"
    # a torque-rate limit of 0.001 Nm/s (5e-7 Nm a tick): the continuous swap trips it early
    res = run_scenario("swap3", overrides=["drives.torque_rate=0.001", "duration=0.1"],
                       out=out)
    rx = res.metrics.reflex
    assert rx is not None and rx["kind"] == "torque_rate" and rx["limit"] == 0.001
    assert res.metrics.powered_off_at == pytest.approx(rx["t"])
    tr = load(out)
    assert [e.kind for e in tr.events if e.kind in ("reflex", "powered_off")] == [
        "reflex", "powered_off"]
    back = first_reflex(tr.events).as_dict()
    assert back.pop("t") == pytest.approx(rx["t"], abs=1e-9)  # (MCAP times: ns)
    assert back == {k: v for k, v in rx.items() if k != "t"}
    assert tr.meta["drives"]["torque_rate"] == [0.001] * 7
    m = metrics.compute(tr)
    assert m.reflex["joint"] == rx["joint"] and m.powered_off_at == pytest.approx(rx["t"])
    assert m.torque_rate_fraction >= 1.0  # the tripping step is over its limit
    k = int(round(rx["t"] / tr.dt))
    assert not tr.tau_applied[k:].any()  # no motor torque from the trip on
    capsys.readouterr()
    assert main(["report", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)["rx"]
    assert rep["reflex"]["joint"] == rx["joint"] and rep["powered_off_at"] == pytest.approx(
        rx["t"])
    assert rep["torque_rate_fraction"] == pytest.approx(m.torque_rate_fraction)


def test_a_continuous_run_trips_nothing_and_reports_null():
    res = run_scenario("swap3", overrides=["duration=0.5"], record=False)
    m = res.metrics
    assert m.reflex is None and m.powered_off_at is None
    assert 0.0 < m.torque_rate_fraction < 0.5
    d = m.as_dict()
    assert d["reflex"] is None and d["powered_off_at"] is None


# ------------------------------------------------------------------ the drives: key


@pytest.mark.parametrize("override, message", [
    ("drives.profile=pandaa", "drives.profile: unknown limit profile 'pandaa'; did you mean "
                              "'panda'?"),
    ("drives.reflexes=[speed]", "drives.reflexes: unknown reflex 'speed'"),
    ("drives.reflexes=3", "drives.reflexes: must be true, false or a list of reflexes"),
    ("drives.torque_rate=[1,2]", "drives.torque_rate: needs one value or 7 values"),
    ("drives.velocity=-1", "drives.velocity: must be a finite number > 0"),
    ("drives.jerk=[1,1,1,1,1,1,true]", "drives.jerk: [6] must be a finite number > 0"),
    # an integer past float's range: said so, not an OverflowError's traceback
    ("drives.torque_rate=1" + "0" * 400, "drives.torque_rate: must be a finite number > 0"),
])
def test_drives_key_errors_say_what_and_where(override, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("?", r"\?")):
        load_scenario(resolve_scenario("swap3"), [override])


def test_drives_key_changes_the_profile_and_cli_exits_2(capsys):
    sc = load_scenario(resolve_scenario("swap3"), ["drives.velocity=[1,1,1,1,2,2,2]",
                                                   "drives.reflexes=[velocity, jerk]"])
    lim = sc.drive_limits
    assert lim.velocity == (1.0,) * 4 + (2.0,) * 3 and lim.reflexes == ("velocity", "jerk")
    assert lim.torque_rate == PANDA_LIMITS.torque_rate  # the rest from the profile
    assert load_scenario(resolve_scenario("swap3"), ["drives.reflexes=false"]).drive_limits \
        .reflexes == ()
    chain = resolve_scenario("scaling/chain7_swap3")
    assert load_scenario(chain).drive_limits.reflexes == ()  # no profile: saturation only
    with pytest.raises(ScenarioError, match="has no limit profile"):
        load_scenario(chain, ["drives.reflexes=[velocity]"])
    with pytest.raises(ScenarioError, match="plant.friction: the model 'chain7' has no"):
        load_scenario(chain, ["plant.friction=true"])
    capsys.readouterr()
    assert main(["validate", "swap3", "--set", "drives.profile=kuka"]) == 2
    assert "drives.profile: unknown limit profile 'kuka'" in capsys.readouterr().err


# ------------------------------------------------------------------ the second arm


def test_iiwa14_model_matches_its_profile_and_starts_away_from_the_wrist_singularity():
    from hqp_bench.robots import ROBOTS

    robot = ROBOTS["iiwa14"]
    m = load_model(robot.model_path)
    assert m.nv == robot.limits.n == 7
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert names == JOINTS  # the Panda's names: the shipped scenarios resolve on either arm
    np.testing.assert_array_equal(np.abs(m.actuator_ctrlrange[:, 1]), robot.limits.torque)
    assert np.degrees(robot.limits.velocity) == pytest.approx([85, 85, 100, 75, 130, 135, 135])
    assert robot.limits.torque_rate is None and robot.limits.reflexes == ("velocity",)
    d = mujoco.MjData(m)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")

    def w(key: str) -> tuple[float, float]:
        d.qpos[:] = m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, key)]
        mujoco.mj_forward(m, d)
        J = np.zeros((6, 7))
        mujoco.mj_jacSite(m, d, J[:3], J[3:], sid)
        # manipulability, and how far columns 5 and 7 (axes 5 and 7) are from equal
        return float(np.sqrt(np.linalg.det(J @ J.T))), float(np.abs(J[:, 4] - J[:, 6]).max())

    assert w("home")[1] < 1e-9  # q6 = 0: axes 5 and 7 in line
    w_ready, apart = w("ready")
    assert w_ready > 0.12 and apart > 0.1
    # a scenario can give the iiwa a torque-rate reflex
    sc = load_scenario(resolve_scenario("iiwa14/swap3"), [
        "drives.torque_rate=1000", "drives.reflexes=[torque_rate, velocity]"])
    assert sc.drive_limits.torque_rate == (1000.0,) * 7
    with pytest.raises(ScenarioError, match="the iiwa14 profile has no torque_rate limit"):
        load_scenario(resolve_scenario("iiwa14/swap3"), ["drives.reflexes=[torque_rate]"])
