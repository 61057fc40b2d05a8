"""Avoidance tasks (paper Sec. IV): joint limits, singularities, obstacles, in closed loop."""

import mujoco
import numpy as np
import pytest

from hqp_bench.control.controller import Controller
from hqp_bench.kernels import build as core
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.model.robot import DEFAULT_MODEL, RobotModel
from hqp_bench.runs.sim import run
from hqp_bench.tasks import FrameTask, PostureTask
from hqp_bench.limits.joint_limit import JointLimitAvoidance
from hqp_bench.limits.obstacle import ObstacleAvoidance
from hqp_bench.limits.singularity import SingularityAvoidance, manipulability
from hqp_bench.trajectory import Ellipse, Quintic

Q_STRETCHED = np.array([0.0, 0.3, 0.0, -1.2, 0.0, 1.5, 0.785])


def max_dtau(tr):
    return float(np.abs(np.diff(tr.tau, axis=0)).max())


# ----------------------------------------------------------------------------- joint limits


def joint_limit_run(dy, mode, duration=2.4):
    robot = RobotModel.from_xml()
    plant = MujocoPlant(q0=Q_STRETCHED)
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.0, dy, 0.0], 0.2, 1.5))
    post = PostureTask("posture", kp=100.0)
    q_min, q_max = robot.limits.q_min.copy(), robot.limits.q_max.copy()
    q_min[0], q_max[0] = np.radians(-10), np.radians(10)
    avoid = [] if mode == "none" else [JointLimitAvoidance(
        q_min, q_max, np.radians(5), kp=400, kv=20, abrupt=(mode == "abrupt"))]
    ctrl = Controller(robot, [ee, post], ["ee", "posture"], avoidance=avoid)
    return run(plant, ctrl, duration, ee_task="ee")


@pytest.fixture(scope="module")
def jl_runs():
    return {(dy, mode): joint_limit_run(dy, mode)
            for dy in (-0.2, 0.2) for mode in ("none", "continuous", "abrupt")}


@pytest.mark.parametrize("dy", [-0.2, 0.2])
def test_joint_limit_holds_on_both_sides(jl_runs, dy):
    free = np.degrees(np.abs(jl_runs[(dy, "none")].q[:, 0]).max())
    cont = np.degrees(np.abs(jl_runs[(dy, "continuous")].q[:, 0]).max())
    abr = np.degrees(np.abs(jl_runs[(dy, "abrupt")].q[:, 0]).max())
    print(f"\ndy={dy}: max |q1| without limit {free:.2f}°, continuous {cont:.2f}°, abrupt {abr:.2f}°")
    assert free > 10.0, "the pull must be strong enough to cross the soft limit"
    assert cont <= 10.0 and abr <= 10.0
    # the side is the right one
    sign = np.sign(jl_runs[(dy, "continuous")].q[-1, 0])
    assert sign == np.sign(jl_runs[(dy, "none")].q[-1, 0])


@pytest.mark.parametrize("dy", [-0.2, 0.2])
def test_joint_limit_insertion_is_continuous(jl_runs, dy):
    cont, abr = jl_runs[(dy, "continuous")], jl_runs[(dy, "abrupt")]
    beta = cont.column("joint_limits")
    assert beta.max() > 0.2  # it did activate
    assert np.abs(np.diff(beta)).max() < 0.01  # β moves a little per tick
    print(f"\ndy={dy}: max per-tick Δτ continuous {max_dtau(cont):.4f}, abrupt {max_dtau(abr):.4f}")
    assert max_dtau(abr) > 10 * max_dtau(cont)
    kinds = [e.kind for e in cont.events]
    assert kinds.count("task_inserted") >= 1


def test_joint_limit_row_leaves_when_the_joint_comes_back():
    robot = RobotModel.from_xml()
    plant = MujocoPlant(q0=Q_STRETCHED)
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.0, -0.2, 0.0], 0.1, 1.0))
    post = PostureTask("posture", kp=100.0)
    q_min, q_max = robot.limits.q_min.copy(), robot.limits.q_max.copy()
    q_min[0], q_max[0] = np.radians(-10), np.radians(10)
    jl = JointLimitAvoidance(q_min, q_max, np.radians(5), kp=400, kv=20)
    ctrl = Controller(robot, [ee, post], ["ee", "posture"], avoidance=[jl])
    # removing the EE task lets the posture task bring joint 1 back out of the buffer
    ctrl.remove("ee", start=1.2, duration=0.6)
    tr = run(plant, ctrl, 3.0, ee_task="ee")
    assert np.degrees(np.abs(tr.q[:, 0]).max()) <= 10.0
    ins = [e for e in tr.events if e.kind == "task_inserted" and e.detail.startswith("joint_limit")]
    rem = [e for e in tr.events if e.kind == "task_removed" and e.detail.startswith("joint_limit")]
    assert ins and rem and rem[-1].t > ins[0].t
    assert tr.column("joint_limits")[-1] == 0.0
    assert max_dtau(tr) < 1.0


def test_joint_limit_rows_match_eq_19():
    robot = RobotModel.from_xml()
    q = Q_STRETCHED.copy()
    q[0] = np.radians(-8.0)
    qd = np.zeros(7)
    qd[0] = -0.3
    robot.update(q, qd)
    q_min, q_max = robot.limits.q_min.copy(), robot.limits.q_max.copy()
    q_min[0], q_max[0] = np.radians(-10), np.radians(10)
    jl = JointLimitAvoidance(q_min, q_max, np.radians(5), kp=400, kv=20)
    rows = jl.rows(robot, 0.0)
    assert [r.key for r in rows] == ["joint_limit:joint1"]
    r = rows[0]
    assert r.lower == pytest.approx(400 * (np.radians(-5) - q[0]) - 20 * qd[0])
    assert r.upper == np.inf and r.J[0] == 1.0 and r.J[1:].sum() == 0.0
    assert r.beta == pytest.approx((lambda u: u * u * (3 - 2 * u))(3 / 5))
    with pytest.raises(ValueError, match="buffer"):
        JointLimitAvoidance(q_min, q_max, np.radians(15))
    with pytest.raises(ValueError, match="3 joint names for 7 joints"):
        JointLimitAvoidance(q_min, q_max, np.radians(5), joint_names=["a", "b", "c"])


def test_joint_depth_is_the_array_formula_to_the_bit():
    """``depth`` (Python floats) against eq. (19)'s activation depth written with numpy,
    ``max((q_min + b - q) / b, (q - (q_max - b)) / b)``, at random states around the limits."""
    rng = np.random.default_rng(21)
    q_min, q_max = np.radians([-166, -101, -166, -176, -166, -1, -166]), \
        np.radians([166, 101, 166, -4, 166, 215, 166])
    b = np.radians(7.3)
    jl = JointLimitAvoidance(q_min, q_max, b)
    RK = core.rows_kernel()
    u = np.zeros(7)
    for _ in range(2000):
        q = rng.uniform(q_min - 2 * b, q_max + 2 * b)
        ref = np.maximum((q_min + b - q) / b, (q - (q_max - b)) / b)
        assert jl.depth(q) == ref.tolist()
        # the compiled core's depths: the same floats, and their largest
        assert RK.joint_depths(q, *jl._edge_arrays, jl.buffer, u) == max(jl.depth(q))
        assert u.tolist() == jl.depth(q)


# ----------------------------------------------------------------------------- singularity


def test_split_rows_span_the_original_task():
    rng = np.random.default_rng(5)
    robot = RobotModel.from_xml()
    for _ in range(10):
        q = robot.limits.q_min + (robot.limits.q_max - robot.limits.q_min) * rng.uniform(0.2, 0.8, 7)
        robot.update(q, np.zeros(7))
        J = robot.site_jacobian("ee")
        b = rng.normal(size=6)
        sa = SingularityAvoidance("ee", w_low=0.0, w_high=10.0)  # always split
        sa.update(J)
        Js, bs = sa.split(J, b)
        post = Level(np.eye(7), np.zeros(7), np.zeros(7))
        x0 = HierarchicalQP(7).solve([Level(J, b, b), post]).x
        x1 = HierarchicalQP(7).solve([Level(Js, bs, bs), post]).x
        np.testing.assert_allclose(x0, x1, atol=1e-9)
        np.testing.assert_allclose(sa.Q.T @ sa.Q, np.eye(6), atol=1e-12)
        # a sign flip of the singular row flips its bound: the same constraint
        Js2, bs2 = Js.copy(), bs.copy()
        Js2[-1] *= -1
        bs2[-1] *= -1
        x2 = HierarchicalQP(7).solve([Level(Js2, bs2, bs2), post]).x
        np.testing.assert_allclose(x1, x2, atol=1e-9)


def near_singular_q(robot):
    """Stretch the arm: joint 4 (elbow) towards straight until w is small."""
    q = np.array([0.0, 0.2, 0.0, -0.25, 0.0, 1.2, 0.785])
    robot.update(q, np.zeros(7))
    return q


def test_deactivated_direction_is_the_one_that_lost_rank():
    robot = RobotModel.from_xml()
    q = near_singular_q(robot)
    J = robot.site_jacobian("ee")
    U, s, _ = np.linalg.svd(J)
    assert s[-1] / s[-2] < 0.2  # one direction is weak
    sa = SingularityAvoidance("ee", w_low=0.0, w_high=10.0)
    sa.update(J)
    assert abs(sa.Q[:, -1] @ U[:, -1]) > 0.98
    # along a path into the singularity the frozen basis stays continuous
    prev = sa.Q.copy()
    worst = 0.0
    for k in range(1, 60):
        qk = q.copy()
        qk[3] = q[3] + 0.002 * k
        robot.update(qk, np.zeros(7))
        sa.update(robot.site_jacobian("ee"))
        worst = max(worst, float(np.abs(sa.Q - prev).max()))
        prev = sa.Q.copy()
    assert worst < 0.05


def jacobian_with_manipulability(w: float) -> np.ndarray:
    """A 6x7 Jacobian whose sqrt(det(J Jᵀ)) is exactly w (one weak direction)."""
    J = np.zeros((6, 7))
    J[:6, :6] = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, w])
    return J


def test_beta_low_pass_follows_the_first_order_closed_form():
    tau, dt = 0.05, 0.0005
    sa = SingularityAvoidance("ee", w_low=0.01, w_high=0.05, filter_time=tau)
    t = 0.0
    assert sa.update(jacobian_with_manipulability(0.08), t) == 1.0
    for k in range(1, 200):  # w drops below w_low at once: target 0
        beta = sa.update(jacobian_with_manipulability(0.005), t + k * dt)
        assert beta == pytest.approx(np.exp(-k * dt / tau), rel=1e-9)
    assert sa.target == 0.0


def test_beta_rate_limit_bounds_every_tick_change():
    rate, dt = 2.0, 0.0005
    sa = SingularityAvoidance("ee", w_low=0.01, w_high=0.05, rate_limit=rate)
    betas = [sa.update(jacobian_with_manipulability(0.08), 0.0)]
    ws = [0.005] * 1200 + [0.08] * 1200  # removal requested, then the return
    for k, w in enumerate(ws, start=1):
        betas.append(sa.update(jacobian_with_manipulability(w), k * dt))
    steps = np.abs(np.diff(betas))
    assert steps.max() <= rate * dt * (1 + 1e-9)
    assert min(betas) == 0.0 and betas[-1] == 1.0  # both ends are reached exactly
    assert betas[int(0.5 / rate / dt)] == pytest.approx(0.5)  # half-way after 0.5/rate s
    assert betas[int(1.0 / rate / dt)] == pytest.approx(0.0, abs=1e-9)  # removed after 1/rate s


def test_beta_without_filter_is_the_papers_ramp():
    sa = SingularityAvoidance("ee", w_low=0.01, w_high=0.05)
    for k, w in enumerate([0.08, 0.04, 0.03, 0.012, 0.03, 0.06]):
        u = min(max((w - 0.01) / 0.04, 0.0), 1.0)
        assert sa.update(jacobian_with_manipulability(w), k * 0.0005) == pytest.approx(u * u * (3 - 2 * u))


@pytest.mark.parametrize("kw", [dict(filter_time=-0.1), dict(rate_limit=-1.0), dict(hysteresis=-0.1),
                                dict(w_low=0.02, w_high=0.02)])
def test_singularity_rejects_out_of_range_parameters(kw):
    with pytest.raises(ValueError):
        SingularityAvoidance("ee", **kw)


# The closed loops below test the controller on a plant that only saturates: with the drives'
# reflexes on, the continuous singularity run trips the velocity reflex at 3.627 s (joint 4,
# 2.180 > 2.175 rad/s) and the obstacle runs at 0.08 s (joint 1, 2.19 rad/s), measured.
NO_REFLEXES = PANDA_LIMITS.with_changes(reflexes=())


def singular_run(mode, duration=6.0):
    robot = RobotModel.from_xml()
    plant = MujocoPlant(drives=NO_REFLEXES)
    ee = FrameTask("ee", kp=400.0, trajectory=Ellipse(0.22, 0.15, [-1, 0, 0], [0, 1, 0], 8.0, 0.0, 1.0))
    post = PostureTask("posture", kp=100.0)
    sing = [] if mode == "none" else [SingularityAvoidance("ee", 0.005, 0.02, abrupt=(mode == "abrupt"))]
    ctrl = Controller(robot, [ee, post], ["ee", "posture"], singularity=sing)
    return run(plant, ctrl, duration, ee_task="ee")


@pytest.mark.slow
def test_singularity_handling_keeps_torque_bounded():
    with_h = singular_run("continuous")
    without = singular_run("none")
    tau_max = RobotModel.from_xml().limits.tau_max
    print(f"\nmin manipulability: with {np.nanmin(with_h.manipulability):.4f}, without "
          f"{np.nanmin(without.manipulability):.4f}; max Δτ/tick with {max_dtau(with_h):.2f} Nm, "
          f"without {max_dtau(without):.2f} Nm; joints at the torque limit: with "
          f"{int((np.abs(with_h.tau) >= tau_max * 0.999).any(0).sum())}, without "
          f"{int((np.abs(without.tau) >= tau_max * 0.999).any(0).sum())}")
    assert np.nanmin(with_h.manipulability) < 0.005  # the arm did enter the singular region
    assert with_h.column("ee:singular").min() == 0.0
    assert np.all(np.abs(with_h.tau) <= tau_max + 1e-9)
    assert np.all(with_h.status == 0)
    # without the handling: torque blows up (several joints hit their limits, big jumps)
    assert max_dtau(without) > 10 * max_dtau(with_h)
    assert (np.abs(without.tau) >= tau_max * 0.999).any(0).sum() >= 3
    # tracking continues in the non-singular directions: the error stays bounded
    err = np.linalg.norm(with_h.ee_pos - with_h.ee_target, axis=1)
    assert err.max() < 0.06


# ----------------------------------------------------------------------------- obstacles

BALL = [0.22, 0.345, 0.7]
ROD = ([0.36, 0.40, 0.3], [0.36, 0.40, 0.6])


def obstacle_model():
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL))
    g = spec.worldbody.add_geom()
    g.name, g.type, g.size, g.pos = "ball", mujoco.mjtGeom.mjGEOM_SPHERE, [0.05, 0, 0], BALL
    r = spec.worldbody.add_geom()
    r.name, r.type, r.size = "rod", mujoco.mjtGeom.mjGEOM_CAPSULE, [0.02, 0, 0]
    r.fromto = ROD[0] + ROD[1]
    for geom in (g, r):
        geom.contype, geom.conaffinity = 1, 1
    return spec.compile()


def test_distance_jacobian_matches_finite_differences():
    m = obstacle_model()
    robot = RobotModel(m)
    av = ObstacleAvoidance(robot, ["ball", "rod"], d_ref=0.15, alpha=0.5)  # wide band: rows
    rng = np.random.default_rng(2)
    q = robot.limits.q_min * 0 + np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785])
    qd = rng.normal(0, 0.5, 7)
    robot.update(q, qd)
    rows = av.rows(robot, 0.0)
    assert rows
    eps = 1e-6
    for row in rows[:6]:
        _, link, obs = row.key.split(":")
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, link)
        o = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, obs)
        robot.update(q + eps * qd, qd)
        d1 = av.distance(g, o, 2.0)[0]
        robot.update(q - eps * qd, qd)
        d0 = av.distance(g, o, 2.0)[0]
        robot.update(q, qd)
        assert row.J @ qd == pytest.approx((d1 - d0) / (2 * eps), abs=1e-5)


@pytest.mark.parametrize("compiled", [False, True])
def test_a_held_pair_that_is_not_looked_at_is_released(compiled):
    """A pair the hysteresis holds whose distance bound puts it beyond the band is not
    measured (pruned) yet released; a held pair that is measured and still near stays held,
    with its row (mutation: skipping the release keeps the far pair's row present)."""
    from hqp_bench.kernels import build as core

    m = obstacle_model()
    robot = RobotModel(m)
    av = ObstacleAvoidance(robot, ["ball", "rod"], d_ref=0.15, alpha=0.1, hysteresis=0.1)
    if compiled:
        av.use_compiled(core.rows_kernel())
    robot.update(np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785]), np.zeros(7))
    near = {r.key for r in av.rows(robot, 0.0)}
    assert 0 < len(near) < 6  # pairs within d_ref + α = 0.25 m (the closest is 0.19 m away)
    far = max(av._pairs, key=lambda p: av.distance(p[0], p[1], 5.0)[0])[2]  # 0.49 m
    av._hyst.present.add(far)  # as if it had been near on an earlier tick
    rows = {r.key for r in av.rows(robot, 0.0005)}
    assert far not in av._hyst.present and far not in rows
    assert rows == near and near <= av._hyst.present


def obstacle_run(mode, duration=3.0):
    m = obstacle_model()
    robot = RobotModel(m)
    plant = MujocoPlant(m, drives=NO_REFLEXES)
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic([0.0, 0.2, 0.0], 0.3, 2.0))
    post = PostureTask("posture", kp=100.0)
    av = ObstacleAvoidance(robot, ["ball", "rod"], d_ref=0.15, alpha=0.05, kp=400, kv=40,
                           abrupt=(mode == "abrupt"), enabled=(mode != "none"))
    ctrl = Controller(robot, [ee, post], ["ee", "posture"], avoidance=[av])
    tr = run(plant, ctrl, duration, ee_task="ee")
    return tr, plant


@pytest.mark.slow
def test_obstacle_avoidance_keeps_distance_and_collides_without():
    with_a, _ = obstacle_run("continuous")
    without, _ = obstacle_run("none")
    abrupt, _ = obstacle_run("abrupt")
    dmin_with = float(np.nanmin(with_a.min_obstacle_distance))
    dmin_without = float(np.nanmin(without.min_obstacle_distance))
    print(f"\nmin distance: with avoidance {dmin_with:.4f} m, without {dmin_without:.4f} m; "
          f"max Δτ/tick continuous {max_dtau(with_a):.3f}, abrupt {max_dtau(abrupt):.3f}")
    assert dmin_with >= 0.15
    assert dmin_without <= 0.0  # a link touches the ball: a collision
    assert max_dtau(abrupt) > 10 * max_dtau(with_a)
    assert with_a.column("obstacles").max() > 0.3
    assert np.all(with_a.status == 0)
