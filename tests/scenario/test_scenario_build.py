"""Scenario files built: the shipped scenarios (listed, validated, built and stepped; the paper's
setups), obstacles compiled into the model, and ``build(abrupt=True)``. The schema, the readable
errors and the overrides are in ``test_scenario.py`` (so are ``FULL``, ``add`` and ``write``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hqp_bench.scenario.build import build
from hqp_bench.scenario.loading import SCENARIOS_DIR, list_scenarios, load_scenario
from hqp_bench.limits.joint_limit import JointLimitAvoidance
from hqp_bench.limits.obstacle import ObstacleAvoidance
from test_scenario import FULL, add, write

SHIPPED = sorted(SCENARIOS_DIR.glob("*.yaml"))


# ------------------------------------------------------------------ shipped scenarios
def test_shipped_scenarios_are_listed():
    names = dict(list_scenarios())
    for n in ("joint_limit", "swap3", "obstacle", "singularity"):
        assert n in names and names[n]


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
@pytest.mark.parametrize("abrupt", [False, True], ids=["continuous", "abrupt"])
def test_shipped_scenario_validates_builds_and_steps(path, abrupt):
    sc = load_scenario(path)
    assert sc.name == path.stem
    b = build(sc, abrupt=abrupt)
    assert b.duration == sc.duration and b.scenario is sc
    assert b.plant.model is b.model
    assert b.obstacles == [o.name for o in sc.obstacles]
    assert np.allclose(b.plant.read().q, sc.q0)
    for _ in range(20):
        st_ = b.plant.read()
        out = b.controller.step(st_.t, st_.q, st_.qd)
        assert np.all(np.isfinite(out.tau)) and out.ok, out.message
        b.plant.write(out.tau)
        b.plant.step()
    assert np.all(np.isfinite(b.plant.read().q))


def test_joint_limit_scenario_matches_the_paper_setup():
    sc = load_scenario(SCENARIOS_DIR / "joint_limit.yaml")
    b = build(sc)
    assert b.ee_task == "ee"
    q_min, q_max = b.soft_limits
    assert q_min[0] == pytest.approx(-math.radians(10)) and q_max[0] == pytest.approx(math.radians(10))
    assert q_min[1] == pytest.approx(b.model.jnt_range[1, 0])  # other joints: the model's range
    (jl,) = b.controller.avoidance
    assert isinstance(jl, JointLimitAvoidance)
    assert jl.buffer == pytest.approx(math.radians(5)) and (jl.kp, jl.kv) == (400.0, 20.0)
    ee = b.controller.tasks["ee"]
    assert np.allclose(ee.trajectory.offset, [0, -0.2, 0]) and ee.trajectory.t0 == 0.5


def test_swap3_scenario_queues_the_paper_reorderings():
    b = build(load_scenario(SCENARIOS_DIR / "swap3.yaml"))
    assert [(r.new_stack, r.start, r.duration) for r in b.requests] == [
        (("T2", "T3", "T1"), 0.0, 5.0), (("T3", "T2", "T1"), 6.0, 10.0), (("T1", "T3", "T2"), 18.0, 10.0)]
    assert list(b.controller.schedule.queue) == b.requests
    fold = b.controller.tasks["T3"]
    assert list(fold.joints) == [0, 3]  # joint1, joint4 -> 0-based
    assert np.allclose(fold.trajectory.offset, np.radians([20, -30]))  # folds (paper)


def test_obstacles_are_compiled_into_the_model():
    import mujoco

    sc = load_scenario(SCENARIOS_DIR / "obstacle.yaml")
    b = build(sc)
    for ob in sc.obstacles:
        g = mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_GEOM, ob.name)
        assert g >= 0 and b.model.geom_bodyid[g] == 0
        assert b.model.geom_contype[g] == 1 and b.model.geom_conaffinity[g] == 1
    rod = mujoco.mj_name2id(b.model, mujoco.mjtObj.mjOBJ_GEOM, "rod")
    seg = next(o for o in sc.obstacles if o.name == "rod")
    assert np.allclose(b.model.geom_pos[rod], (np.array(seg.from_) + seg.to) / 2)
    assert b.model.geom_size[rod][1] == pytest.approx(np.linalg.norm(np.subtract(seg.to, seg.from_)) / 2)


def test_box_orientation_from_euler_degrees(tmp_path):
    import mujoco

    sc = load_scenario(write(tmp_path, add(
        "obstacles:\n  - {name: b, type: box, pos: [1, 1, 0.2], size: [0.1, 0.05, 0.02], euler_deg: [0, 0, 90]}\n")))
    m = build(sc).model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "b")
    assert np.allclose(m.geom_quat[g], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])


def test_build_abrupt_switches_every_strategy(tmp_path):
    sc = load_scenario(write(tmp_path, FULL))
    smooth, abrupt = build(sc), build(sc, abrupt=True)
    assert [r.strategy for r in smooth.requests] == ["continuous", "interpolate", "continuous"]
    assert [r.profile for r in smooth.requests] == ["smoothstep", "tanh", "smoothstep"]
    assert [r.strategy for r in abrupt.controller.schedule.queue] == ["abrupt"] * 3
    assert [r.new_stack for r in abrupt.requests] == [r.new_stack for r in smooth.requests] == [
        ("ee", "fold", "posture"), ("fold", "ee", "posture"), ("ee", "posture")]
    assert abrupt.controller.default_strategy == "abrupt"
    assert smooth.controller.default_strategy == "continuous"
    kinds = {type(a) for a in abrupt.controller.avoidance}
    assert kinds == {JointLimitAvoidance, ObstacleAvoidance}
    assert all(a.abrupt for a in abrupt.controller.avoidance)
    assert not any(a.abrupt for a in smooth.controller.avoidance)
    assert abrupt.controller.singularity["ee"].abrupt and not smooth.controller.singularity["ee"].abrupt
    assert smooth.abrupt is False and abrupt.abrupt is True


def test_disabled_avoidance_is_not_built(tmp_path):
    sc = load_scenario(write(tmp_path, FULL), ["avoidance.joint_limits.enabled=false",
                                               "avoidance.singularity.enabled=false",
                                               "avoidance.obstacles.enabled=false"])
    b = build(sc)
    # obstacle avoidance off: a measuring-only source remains, so distances are still recorded
    (meas,) = b.controller.avoidance
    assert isinstance(meas, ObstacleAvoidance) and not meas.enabled
    assert b.controller.singularity == {}
    assert b.soft_limits is None and b.obstacles == ["ball"]  # the obstacle is still in the model
