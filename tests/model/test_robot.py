"""The controller's robot model against MuJoCo's own references and finite differences."""

import mujoco
import numpy as np
import pytest

from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_xml()


def random_state(robot, rng):
    lo, hi = robot.limits.q_min, robot.limits.q_max
    q = lo + (hi - lo) * rng.uniform(0.1, 0.9, robot.n)
    qd = rng.normal(0.0, 1.0, robot.n)
    return q, qd


def test_inverse_dynamics_matches_mj_inverse(robot):
    rng = np.random.default_rng(1)
    m = robot.model
    d = mujoco.MjData(m)
    for _ in range(20):
        q, qd = random_state(robot, rng)
        qdd = rng.normal(0.0, 3.0, robot.n)
        robot.update(q, qd)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(robot.inverse_dynamics(qdd), d.qfrc_inverse, atol=1e-9)


def test_inverse_dynamics_reproduces_forward_simulation(robot):
    """τ = M q̈ + h applied to the plant produces q̈ (the plant's own forward dynamics)."""
    rng = np.random.default_rng(2)
    plant = MujocoPlant()
    for _ in range(10):
        q, qd = random_state(robot, rng)
        qdd = rng.normal(0.0, 2.0, robot.n)
        robot.update(q, qd)
        tau = robot.inverse_dynamics(qdd)
        plant.data.qpos[:], plant.data.qvel[:] = q, qd
        plant.data.ctrl[:] = tau
        mujoco.mj_forward(plant.model, plant.data)
        if np.all(np.abs(tau) <= plant.tau_max):
            np.testing.assert_allclose(plant.data.qacc, qdd, atol=1e-8)


def test_jdot_qdot_matches_finite_differences(robot):
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(20):
        q, qd = random_state(robot, rng)
        robot.update(q, qd)
        jdqd = robot.site_jdot_qdot("ee")
        robot.update(q + eps * qd, qd)
        Jp = robot.site_jacobian("ee")
        robot.update(q - eps * qd, qd)
        Jm = robot.site_jacobian("ee")
        fd = (Jp - Jm) / (2 * eps) @ qd
        np.testing.assert_allclose(jdqd, fd, atol=1e-6)


def test_jacobian_matches_finite_differences_of_pose(robot):
    rng = np.random.default_rng(4)
    q, _ = random_state(robot, rng)
    robot.update(q, np.zeros(robot.n))
    J = robot.site_jacobian("ee")
    eps = 1e-7
    for j in range(robot.n):
        dq = np.zeros(robot.n)
        dq[j] = eps
        robot.update(q + dq, np.zeros(robot.n))
        p1, _ = robot.site_pose("ee")
        robot.update(q - dq, np.zeros(robot.n))
        p0, _ = robot.site_pose("ee")
        np.testing.assert_allclose((p1 - p0) / (2 * eps), J[:3, j], atol=1e-6)


def test_robot_model_is_independent_of_plant():
    plant = MujocoPlant()
    robot = RobotModel(plant.model)
    robot.update(np.zeros(7), np.ones(7))
    assert robot.data is not plant.data
    assert not np.allclose(plant.data.qvel, 1.0)
    # contacts are off in the controller's copy only
    assert plant.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT) == 0


def test_unknown_site_is_a_clear_error(robot):
    with pytest.raises(KeyError, match="site 'nope'"):
        robot.site_pose("nope")


def test_missing_model_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        RobotModel.from_xml(tmp_path / "absent.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="does not load"):
        RobotModel.from_xml(bad)


def test_plant_saturates_and_reports():
    plant = MujocoPlant()
    tau = np.array([100.0, -100.0, 0, 0, 20.0, 0, 0])
    plant.write(tau)
    assert plant.saturated.tolist() == [True, True, False, False, True, False, False]
    np.testing.assert_allclose(plant.applied[[0, 1, 4]], [87.0, -87.0, 12.0])
    with pytest.raises(ValueError, match="finite"):
        plant.write(np.full(7, np.nan))


def test_plant_steps_at_2khz():
    plant = MujocoPlant()
    assert plant.dt == pytest.approx(0.0005)
    s0 = plant.read()
    plant.write(np.zeros(7))
    plant.step()
    s1 = plant.read()
    assert s1.t - s0.t == pytest.approx(0.0005)
