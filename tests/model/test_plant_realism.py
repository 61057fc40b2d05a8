"""Plant realism: measurement noise and delay, identified joint friction, external pushes."""

from __future__ import annotations

import textwrap

import mujoco
import numpy as np
import pytest

from hqp_bench.scenario.build import build
from hqp_bench.control.controller import Controller
from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.model.plant import (
    FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3, MujocoPlant, Push, panda_friction,
)
from hqp_bench.model.robot import DEFAULT_MODEL, RobotModel, load_model
from hqp_bench.scenario.loading import parse_scenario
from hqp_bench.runs.sim import run
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.trajectory import Quintic


def make_controller():
    robot = RobotModel.from_xml()
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.1, 0.0, 0.0], 0.0, 1.0))
    post = PostureTask("posture", kp=100.0)
    return Controller(robot, [ee, post], ["ee", "posture"])


def true_ee(plant) -> np.ndarray:
    """The EE position of the plant's exact current state (not the measurement)."""
    robot = RobotModel(plant.model)
    st = plant.true_state()
    robot.update(st.q, st.qd)
    return robot.data.site_xpos[robot.site_id("ee")].copy()


# ------------------------------------------------------------------ defaults and signature


def test_defaults_are_the_ideal_plant_and_positional_signature_works():
    m = load_model(DEFAULT_MODEL)
    q0 = np.array([0.1, -0.7, 0.0, -2.3, 0.0, 1.6, 0.8])
    qd0 = np.full(7, 0.05)
    p = MujocoPlant(m, q0, qd0)
    st = p.read()
    assert np.array_equal(st.q, q0) and np.array_equal(st.qd, qd0) and st.t == 0.0
    assert p.noise_std == 0.0 and p.delay_ticks == 0 and not p.friction and p.pushes == []
    p.write(np.zeros(7))
    p.step()
    assert np.all(p.data.qfrc_applied == 0) and np.all(p.data.xfrc_applied == 0)
    assert np.array_equal(p.read().q, p.true_state().q)
    with pytest.raises(ValueError, match="finite"):
        p.write(np.array([0, 0, np.nan, 0, 0, 0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        p.write(np.array([0, 0, np.inf, 0, 0, 0, 0.0]))
    p.write(np.full(7, 100.0))  # a 100 Nm step in one tick: the torque-rate reflex trips
    assert p.drives.reflex.kind == "torque_rate" and not p.applied.any()
    # saturation semantics unchanged (the reflexes off)
    p = MujocoPlant(m, q0, qd0, drives=PANDA_LIMITS.with_changes(reflexes=()))
    p.write(np.full(7, 100.0))
    assert p.saturated.all() and np.array_equal(p.applied, [87, 87, 87, 87, 12, 12, 12])


# ------------------------------------------------------------------ noise


def noise_samples(seed, n_ticks=2000, **kw):
    p = MujocoPlant(noise_std=1e-3, noise_seed=seed, **kw)
    dq, dqd = [], []
    for _ in range(n_ticks):
        meas, true = p.read(), p.true_state()
        again = p.read()  # one sample per tick: a second read gives the same sample
        assert np.array_equal(again.q, meas.q) and np.array_equal(again.qd, meas.qd)
        assert meas.t == true.t
        dq.append(meas.q - true.q)
        dqd.append(meas.qd - true.qd)
        p.write(np.zeros(7))  # the arm falls: the true state changes every tick
        p.step()
    return np.array(dq), np.array(dqd)


def test_noise_has_the_requested_std_and_is_deterministic():
    dq, dqd = noise_samples(seed=3)
    assert dq.shape == (2000, 7)
    # per joint and overall, within 20 % of the requested std; zero mean
    assert np.all(np.abs(dq.std(axis=0) / 1e-3 - 1) < 0.2), dq.std(axis=0)
    assert abs(dq.std() / 1e-3 - 1) < 0.05
    assert np.all(np.abs(dqd.std(axis=0) / 1e-2 - 1) < 0.2), dqd.std(axis=0)  # 10 x on q̇
    assert np.abs(dq.mean()) < 1e-4
    # deterministic for a seed, different for another seed
    dq2, dqd2 = noise_samples(seed=3)
    assert np.array_equal(dq, dq2) and np.array_equal(dqd, dqd2)
    dq3, _ = noise_samples(seed=4, n_ticks=50)
    assert not np.allclose(dq3, dq[:50])


def test_separate_velocity_noise_and_bad_values():
    p = MujocoPlant(noise_std=1e-3, noise_std_qd=0.0)
    st = p.read()
    assert np.array_equal(st.qd, p.true_state().qd) and not np.array_equal(st.q, p.true_state().q)
    with pytest.raises(ValueError, match="noise_std"):
        MujocoPlant(noise_std=-1.0)
    with pytest.raises(ValueError, match="delay_ticks"):
        MujocoPlant(delay_ticks=-1)
    with pytest.raises(ValueError, match="delay_ticks"):
        MujocoPlant(delay_ticks=1.5)


# ------------------------------------------------------------------ delay


@pytest.mark.parametrize("d", [1, 3])
def test_delay_returns_the_state_of_d_ticks_ago(d):
    p = MujocoPlant(delay_ticks=d)
    init = p.true_state()
    truth = []
    for k in range(40):
        truth.append(p.true_state())
        meas = p.read()
        ref = truth[k - d] if k >= d else init
        assert np.array_equal(meas.q, ref.q) and np.array_equal(meas.qd, ref.qd), k
        assert meas.t == truth[k].t  # the sample is stale, the clock is not
        if k > d:
            assert not np.allclose(meas.q, truth[k].q)  # the delay is visible (the arm falls)
        p.write(np.full(7, 0.5))
        p.step()


# ------------------------------------------------------------------ friction


def test_friction_formula_at_a_few_velocities():
    p1, p2, p3 = FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3
    for v in (-2.0, -0.3, -0.01, 0.0, 0.004, 0.05, 0.5, 2.0):
        qd = np.full(7, v)
        ref = p1 / (1 + np.exp(-p2 * (qd + p3))) - p1 / (1 + np.exp(-p2 * p3))
        assert np.allclose(panda_friction(qd), ref, rtol=1e-12, atol=1e-14), v
        assert np.all(np.sign(panda_friction(qd)) == np.sign(v))  # opposes motion when negated
    assert np.array_equal(panda_friction(np.zeros(7)), np.zeros(7))
    # values by hand: joint 4 at +1 rad/s; large speeds saturate near φ1 (no overflow)
    v4 = 1.279 / (1 + np.exp(-5.59 * 1.0362)) - 1.279 / (1 + np.exp(-5.59 * 0.0362))
    assert panda_friction(np.ones(7))[3] == pytest.approx(v4, rel=1e-12)
    assert np.all(np.isfinite(panda_friction(np.full(7, 1e6))))
    assert np.allclose(panda_friction(np.full(7, 1e3)), p1 - p1 / (1 + np.exp(-p2 * p3)))


def coast(friction, ticks=400):
    """Zero torque, no gravity, from a moving start: only damping (and friction) dissipate."""
    m = load_model(DEFAULT_MODEL)
    m.opt.gravity[:] = 0.0
    qd0 = np.array([0.4, -0.4, 0.4, 0.4, -0.6, 0.6, -0.6])
    p = MujocoPlant(m, qd0=qd0, friction=friction)
    M = np.zeros((7, 7))
    energy, speed = [], []
    for _ in range(ticks):
        mujoco.mj_forward(p.model, p.data)
        mujoco.mj_fullM(p.model, p.data, M)
        qd = p.data.qvel
        energy.append(0.5 * qd @ M @ qd)
        speed.append(np.abs(qd).copy())
        qd_before = qd.copy()
        p.write(np.zeros(7))
        p.step()
        if friction:  # the applied force is -τ_f of the velocity at the start of the step
            assert np.allclose(p.data.qfrc_applied, -panda_friction(qd_before))
            assert np.allclose(p.friction_force, -panda_friction(qd_before))
    return np.array(energy), np.array(speed)


def test_friction_decelerates_the_arm_faster():
    e0, s0 = coast(False)
    e1, s1 = coast(True)
    assert e0[0] == pytest.approx(e1[0])
    assert np.all(np.diff(e1) <= 1e-12)  # friction only dissipates
    # after 0.2 s: over three times the kinetic energy dissipated (damping alone: ~7 %) and
    # much less joint speed left with friction
    assert e0[0] - e1[-1] > 3.0 * (e0[0] - e0[-1]), (e1[-1], e0[-1])
    assert s1[-1].sum() < 0.7 * s0[-1].sum(), (s1[-1], s0[-1])
    assert np.all(s1[-1] < s0[-1])  # on every joint


def test_friction_needs_the_7_joint_panda():
    xml = """<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size="0.1" mass="1"/>
             </body></worldbody><actuator><motor joint="j" ctrlrange="-1 1" ctrllimited="true"/>
             </actuator></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    MujocoPlant(m)  # fine without friction
    with pytest.raises(ValueError, match="nv=1"):
        MujocoPlant(m, friction=True)


# ------------------------------------------------------------------ pushes

PUSH_T0, PUSH_DUR = 0.5, 0.1  # during the 0..1 s reach


def test_push_on_link5_during_a_reach_deviates_then_recovers():
    plant = MujocoPlant(pushes=[Push(PUSH_T0, PUSH_DUR, "link5", (0.0, 50.0, 0.0))])
    active = []
    orig = plant.step

    def step():
        orig()
        active.append(plant.push_active)
        if plant.push_active:
            bid = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "link5")
            assert np.array_equal(plant.data.xfrc_applied[bid], [0, 50, 0, 0, 0, 0])

    plant.step = step
    tr = run(plant, make_controller(), 2.2, ee_task="ee")
    assert not tr.error and np.all(np.isfinite(tr.tau))
    assert sum(active) == 200  # 0.1 s at 2 kHz, [t, t + duration)
    assert active.index(True) == 1000
    err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
    t = tr.t
    before = err[t < PUSH_T0].max()
    during = err[(t >= PUSH_T0) & (t < PUSH_T0 + PUSH_DUR)].max()
    after = t >= PUSH_T0 + PUSH_DUR
    assert before < 1e-4
    assert during > 3e-3, during  # measurable deviation (about 1 cm)
    late = np.flatnonzero(after & (err >= 1e-3))
    recovery = (t[late[-1]] + plant.dt - (PUSH_T0 + PUSH_DUR)) if len(late) else 0.0
    assert recovery < 1.5, recovery
    assert err[-1] < 1e-4


def test_push_body_errors_and_forms():
    with pytest.raises(ValueError, match="'link9'"):
        MujocoPlant(pushes=[Push(0.1, 0.1, "link9", (1.0, 0.0, 0.0))])
    with pytest.raises(ValueError, match="'world'"):
        MujocoPlant(pushes=[(0.1, 0.1, "world", (1.0, 0.0, 0.0))])
    with pytest.raises(ValueError, match="force"):
        MujocoPlant(pushes=[(0.1, 0.1, "link5", (1.0, 0.0))])
    p = MujocoPlant(pushes=[{"t": 0.0, "duration": 0.001, "body": "hand", "force": [0, 0, -5]},
                            (0.0, 0.0005, "hand", [0, 0, -5])])
    bid = mujoco.mj_name2id(p.model, mujoco.mjtObj.mjOBJ_BODY, "hand")
    seen = []
    for _ in range(4):
        p.step()
        seen.append(p.data.xfrc_applied[bid, 2])
    assert seen == [-10.0, -5.0, 0.0, 0.0]  # overlapping pushes add; each ends on time


# ------------------------------------------------------------------ all together, closed loop


def test_controller_is_stable_with_noise_delay_and_friction():
    # the reflexes off: the noise makes torque steps of up to 0.62 Nm per tick, over the
    # Panda's 1,000 Nm/s (test_noise_trips_the_torque_rate_reflex); this is about stability
    plant = MujocoPlant(noise_std=1e-4, delay_ticks=1, friction=True, noise_seed=7,
                        drives=PANDA_LIMITS.with_changes(reflexes=()))
    tr = run(plant, make_controller(), 2.0, ee_task="ee")
    assert not tr.error and np.all(np.isfinite(tr.tau))
    final = np.linalg.norm(true_ee(plant) - tr.ee_target[-1])
    assert final < 5e-3, final
    # tracking through the whole reach (measured-state EE, friction is unmodelled): < 2 mm
    assert np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1).max() < 2e-3
    # no oscillation building up and no noise amplification: torque inside the limits, small
    # tick-to-tick torque steps (about 0.6 Nm here; 18 Nm with noise_std 3e-3)
    assert not tr.saturated.any()
    assert np.abs(tr.tau).max() < 60.0
    assert np.abs(np.diff(tr.tau, axis=0)).max() < 3.0
    assert np.abs(plant.true_state().qd).max() < 0.05


# ------------------------------------------------------------------ build


SCENARIO = textwrap.dedent("""\
    name: t
    duration: 1.0
    plant:
      noise_std: 2.0e-4
      delay_ticks: 2
      friction: true
      pushes:
        - {t: 0.3, duration: 0.05, body: link5, force: [0, 50, 0]}
        - {t: 0.6, duration: 0.1, body: hand, force: [0, 0, -10]}
    tasks:
      - {name: ee, type: frame, kp: 400}
      - {name: posture, type: posture, kp: 100}
    stack: [ee, posture]
    """)


def test_build_applies_the_plant_options():
    b = build(parse_scenario(SCENARIO))
    p = b.plant
    assert p.noise_std == 2e-4 and p.noise_std_qd == pytest.approx(2e-3)
    assert p.delay_ticks == 2 and p.friction is True
    assert p.pushes == [Push(0.3, 0.05, "link5", (0.0, 50.0, 0.0)),
                        Push(0.6, 0.1, "hand", (0.0, 0.0, -10.0))]
    assert p.model is b.model
    plain = build(parse_scenario(SCENARIO.split("plant:")[0] + SCENARIO.split("- {t: 0.6")[1]
                                 .split("\n", 1)[1]))
    q = plain.plant
    assert q.noise_std == 0.0 and q.delay_ticks == 0 and not q.friction and q.pushes == []


def test_noise_trips_the_torque_rate_reflex():
    """The same loop with the Panda's reflexes: the noise's torque steps power the arm off."""
    plant = MujocoPlant(noise_std=1e-4, delay_ticks=1, friction=True, noise_seed=7)
    tr = run(plant, make_controller(), 2.0, ee_task="ee")
    assert plant.powered_off and plant.drives.reflex.kind == "torque_rate"
    assert [e.kind for e in tr.events if e.kind in ("reflex", "powered_off")] == [
        "reflex", "powered_off"]
