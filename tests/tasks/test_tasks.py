"""The task types against independent references: MuJoCo's forward kinematics differentiated
numerically (no Jacobian of ours), the PD law written out, and closed-loop use from YAML.

Covers the two 3-D end-effector task types (``position``, ``orientation``), the posture task and
the registry (validation, building and the docs read it)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hqp_bench.scenario.build import build
from hqp_bench.model.robot import RobotModel
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import load_scenario
from hqp_bench.runs.sim import run
from hqp_bench.tasks import PostureTask
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.tasks.orientation import OrientationTask, rotation_exp
from hqp_bench.tasks.position import PositionTask
from hqp_bench.tasks.registry import TASK_TYPES
from hqp_bench.trajectory import Quintic

ROOT = Path(__file__).resolve().parents[2]
RNG = np.random.default_rng(15)


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_xml()


def _fk(robot: RobotModel, q: np.ndarray, site: str = "ee") -> tuple[np.ndarray, np.ndarray]:
    """Site position and rotation from MuJoCo's forward kinematics on a fresh MjData."""
    d = mujoco.MjData(robot.model)
    d.qpos[:] = q
    mujoco.mj_kinematics(robot.model, d)
    sid = robot.site_id(site)
    return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()


def _states(n: int = 4):
    lo, hi = [0.8 * x for x in (np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8]),
                                np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8]))]
    for _ in range(n):
        yield RNG.uniform(lo, hi), RNG.uniform(-1.0, 1.0, 7), RNG.uniform(-3.0, 3.0, 7)


def test_position_rows_match_finite_differences_of_mujoco_kinematics(robot):
    """J q̈ + J̇q̇ (the task's rows) is the second time derivative of the site position along
    q(t) = q + t q̇ + ½ t² q̈, and J q̇ its first, both by central differences of mj_kinematics."""
    task = PositionTask("p", kp=0.0, kd=0.0)
    h = 1e-4
    for q, qd, qdd in _states():
        robot.update(q, qd)
        rows = task.rows(robot, 0.0)
        p = [_fk(robot, q + s * qd + 0.5 * s * s * qdd)[0] for s in (-h, 0.0, h)]
        vel = (p[2] - p[0]) / (2 * h)
        acc = (p[2] - 2 * p[1] + p[0]) / h**2
        assert rows.J.shape == (3, 7) and rows.m == 3
        assert np.allclose(rows.J @ qd, vel, atol=1e-7)
        assert np.allclose(rows.J @ qdd + rows.Jdqd, acc, atol=1e-4 * (1 + np.abs(acc).max()))


def test_orientation_rows_match_finite_differences_of_mujoco_kinematics(robot):
    """ω = J_ω q̇ and ω̇ = J_ω q̈ + J̇_ω q̇ against ω(t) = log(R(t+δ) R(t-δ)ᵀ) / 2δ (world
    frame) from mj_kinematics, differentiated once more for ω̇."""
    task = OrientationTask("o", kp=0.0, kd=0.0)
    h, dlt = 1e-3, 1e-5

    def omega(q, qd, qdd, s):
        Ra = _fk(robot, q + (s + dlt) * qd + 0.5 * (s + dlt) ** 2 * qdd)[1]
        Rb = _fk(robot, q + (s - dlt) * qd + 0.5 * (s - dlt) ** 2 * qdd)[1]
        return rotation_log(Ra @ Rb.T) / (2 * dlt)

    for q, qd, qdd in _states():
        robot.update(q, qd)
        rows = task.rows(robot, 0.0)
        w0 = omega(q, qd, qdd, 0.0)
        dw = (omega(q, qd, qdd, h) - omega(q, qd, qdd, -h)) / (2 * h)
        assert rows.J.shape == (3, 7)
        assert np.allclose(rows.J @ qd, w0, atol=1e-6)
        assert np.allclose(rows.J @ qdd + rows.Jdqd, dw, atol=1e-4 * (1 + np.abs(dw).max()))


def test_position_and_orientation_pd_laws(robot):
    """Errors from MuJoCo's poses (reference fixed at start), a_des = K_p e - K_d v."""
    q0 = robot.model.key_qpos[0].copy()
    robot.update(q0, np.zeros(7))
    kp, kd = np.array([100.0, 200.0, 300.0]), np.array([10.0, 20.0, 30.0])
    pos, ori = PositionTask("p", kp=kp, kd=kd), OrientationTask("o", kp=kp, kd=kd)
    pos.start(robot, 0.0)
    ori.start(robot, 0.0)
    p0, R0 = _fk(robot, q0)
    q1, qd1 = q0 + RNG.uniform(-0.05, 0.05, 7), RNG.uniform(-0.5, 0.5, 7)
    robot.update(q1, qd1)
    p1, R1 = _fk(robot, q1)
    rp, ro = pos.rows(robot, 0.0), ori.rows(robot, 0.0)
    assert np.allclose(pos.error, p0 - p1, atol=1e-12)
    assert np.allclose(ro.lower, kp * rotation_log(R0 @ R1.T) - kd * (ro.J @ qd1), atol=1e-12)
    assert np.allclose(rp.lower, kp * (p0 - p1) - kd * (rp.J @ qd1), atol=1e-12)
    assert rp.lower is rp.upper and ro.lower is ro.upper  # equality tasks
    # the error vanishes once the reference is reached
    robot.update(q0, np.zeros(7))
    ori.rows(robot, 0.0)
    pos.rows(robot, 0.0)
    assert np.abs(ori.error).max() < 1e-12 and np.abs(pos.error).max() < 1e-12


def test_orientation_reference_is_a_rotation_about_a_fixed_axis():
    """R_ref(t) = exp(r(t)) R0; ω_ref = ṙ matches log(R_ref(t+h) R_ref(t-h)ᵀ)/2h."""
    task = OrientationTask("o", trajectory=Quintic(np.radians([10.0, -20.0, 30.0]), 0.1, 1.0))
    task.R0 = rotation_exp(np.array([0.3, -0.2, 0.5]))
    h = 1e-6
    for t in (0.0, 0.3, 0.6, 1.2):
        R, w, _ = task.reference(t)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        fd = rotation_log(task.reference(t + h)[0] @ task.reference(t - h)[0].T) / (2 * h)
        assert np.allclose(w, fd, atol=1e-6)
    assert np.allclose(rotation_log(task.reference(1.2)[0] @ task.R0.T), np.radians([10, -20, 30]))


def test_rotation_exp_inverts_rotation_log():
    for _ in range(20):
        r = RNG.normal(size=3)
        r *= RNG.uniform(0.0, 3.0) / np.linalg.norm(r)
        R = rotation_exp(r)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(rotation_log(R), r, atol=1e-9)


def test_posture_task_is_joint_pd_on_every_joint(robot):
    q0 = robot.model.key_qpos[0].copy()
    robot.update(q0, np.zeros(7))
    target = q0 + 0.1
    task = PostureTask("posture", n=7, kp=50.0, kd=5.0, target=target,
                       trajectory=Quintic(np.full(7, 0.2), 0.0, 1.0))
    q, qd = q0 + RNG.uniform(-0.1, 0.1, 7), RNG.uniform(-1, 1, 7)
    robot.update(q, qd)
    rows = task.rows(robot, 0.5)
    off, vel, acc = task.trajectory.sample(0.5)
    assert np.array_equal(rows.J, np.eye(7)) and not rows.Jdqd.any()
    assert np.allclose(rows.lower, acc + 5.0 * (vel - qd) + 50.0 * (target + off - q))
    assert np.allclose(task.error, target + off - q)


POSITION = textwrap.dedent("""\
    name: reach
    duration: 0.6
    tasks:
      - name: pos
        type: position
        kp: 400
        trajectory: {type: quintic, offset: [0.05, 0.0, -0.03], duration: 0.4}
      - {name: posture, type: posture, kp: 25}
    stack: [pos, posture]
    """)


def test_position_task_from_yaml_reaches_its_offset(tmp_path):
    path = tmp_path / "reach.yaml"
    path.write_text(POSITION)
    b = build(load_scenario(path))
    assert isinstance(b.controller.tasks["pos"], PositionTask)
    p0 = _fk(b.robot, b.scenario.q0)[0]
    tr = run(b.plant, b.controller, b.duration)
    assert tr.n_ticks == 1200 and not tr.status[: tr.n_ticks].any()
    assert np.linalg.norm(_fk(b.robot, tr.q[tr.n_ticks - 1])[0] - p0 - [0.05, 0.0, -0.03]) < 1e-3


SCENARIO = textwrap.dedent("""\
    name: ee3
    duration: 0.6
    tasks:
      - name: pos
        type: position
        kp: 400
        trajectory: {type: quintic, offset: [0.05, 0.0, -0.03], duration: 0.4}
      - name: ori
        type: orientation
        kp: 1e2
        trajectory: {type: line, offset_deg: [0, 0, 10], duration: 0.4}
      - {name: posture, type: posture, kp: 25}
    stack: [pos, ori, posture]
    """)


def test_position_and_orientation_tasks_from_yaml_track_their_references(tmp_path):
    path = tmp_path / "ee3.yaml"
    path.write_text(SCENARIO)
    b = build(load_scenario(path))
    pos, ori = b.controller.tasks["pos"], b.controller.tasks["ori"]
    assert isinstance(pos, PositionTask) and isinstance(ori, OrientationTask)
    p0, R0 = _fk(b.robot, b.scenario.q0)
    tr = run(b.plant, b.controller, b.duration)
    assert tr.n_ticks == 1200 and not tr.status[: tr.n_ticks].any()
    p1, R1 = _fk(b.robot, tr.q[tr.n_ticks - 1])
    assert np.linalg.norm(p1 - p0 - [0.05, 0.0, -0.03]) < 1e-3  # m
    assert np.degrees(np.linalg.norm(rotation_log(R1 @ R0.T) - np.radians([0, 0, 10]))) < 0.5


def test_unknown_task_type_lists_the_registered_ones(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(SCENARIO.replace("type: position", "type: pose"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert f"(choose one of {', '.join(TASK_TYPES)})" in str(e.value)
    assert {"frame", "posture", "joints", "position", "orientation"} <= set(TASK_TYPES)


def test_every_registered_task_type_is_documented():
    """The docs' list of task types is the registry's."""
    text = (ROOT / "docs" / "scenarios.md").read_text()
    listed = set(re.findall(r"^\| `(\w+)` \|", text[text.index("### `tasks`"):
                                                  text.index("### `trajectory`")], re.M))
    assert set(TASK_TYPES) <= listed, set(TASK_TYPES) - listed


def test_orientation_task_refuses_an_ellipse(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(SCENARIO.replace("{type: line, offset_deg: [0, 0, 10], duration: 0.4}",
                                     "{type: ellipse, a: 0.1, b: 0.1, period: 2}"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value).endswith(":11: tasks[1].trajectory.type: orientation tasks follow hold, "
                                 "quintic, line trajectories (got 'ellipse')")
