"""The task types against independent references: MuJoCo's forward kinematics differentiated
numerically (no Jacobian of ours), the PD law written out, and closed-loop use from YAML.

Covers the posture task and the registry (validation, building and the docs read it)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hqp_bench.build import build
from hqp_bench.robot import RobotModel
from hqp_bench.scenario import ScenarioError, load_scenario
from hqp_bench.sim import run
from hqp_bench.tasks import PostureTask
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.tasks.position import PositionTask
from hqp_bench.tasks.registry import TASK_TYPES
from hqp_bench.trajectory import Quintic

ROOT = Path(__file__).resolve().parents[1]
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


def test_unknown_task_type_lists_the_registered_ones(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: t\nduration: 1\ntasks:\n  - {name: a, type: pose}\nstack: [a]\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value).endswith(f"bad.yaml:4: tasks[0].type: unknown type 'pose' "
                                 f"(choose one of {', '.join(TASK_TYPES)})")
    assert {"frame", "posture", "joints", "position"} <= set(TASK_TYPES)


def test_every_registered_task_type_is_documented():
    """The docs' list of task types is the registry's."""
    text = (ROOT / "docs" / "scenarios.md").read_text()
    listed = set(re.findall(r"^\| `(\w+)` \|", text[text.index("### `tasks`"):
                                                  text.index("### `trajectory`")], re.M))
    assert set(TASK_TYPES) <= listed, set(TASK_TYPES) - listed
