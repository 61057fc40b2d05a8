"""Acceptance of the shipped scenarios (shortened versions; `make run` runs them in full)."""

import numpy as np
import pytest

from hqp_bench.robot import RobotModel
from hqp_bench.runner import run_scenario

TAU_MAX = RobotModel.from_xml().limits.tau_max


def go(name, duration, abrupt=False, overrides=()):
    return run_scenario(name, overrides=list(overrides), abrupt=abrupt, record=False,
                        duration=duration)


@pytest.mark.slow
def test_joint_limit_scenario():
    with_t = go("joint_limit", 3.6)
    without = go("joint_limit", 3.6, overrides=["avoidance.joint_limits.enabled=false"])
    abrupt = go("joint_limit", 3.6, abrupt=True)
    q1 = lambda r: np.degrees(np.abs(r.trace.q[:, 0]).max())  # noqa: E731
    print(f"\nmax |q1|: continuous {q1(with_t):.2f}°, abrupt {q1(abrupt):.2f}°, "
          f"no limit task {q1(without):.2f}°")
    assert q1(with_t) <= 10.0 and q1(abrupt) <= 10.0
    assert q1(without) > 10.0
    assert abrupt.metrics.max_dtau > 10 * with_t.metrics.max_dtau


@pytest.mark.slow
def test_obstacle_scenario():
    with_a = go("obstacle", 3.6)
    without = go("obstacle", 3.6, overrides=["avoidance.obstacles.enabled=false"])
    print(f"\nmin distance: with {with_a.metrics.min_obstacle_distance:.4f} m, without "
          f"{without.metrics.min_obstacle_distance:.4f} m")
    assert with_a.metrics.min_obstacle_distance >= 0.15
    assert without.metrics.min_obstacle_distance <= 0.0  # a link collides


@pytest.mark.slow
def test_singularity_scenario():
    r = go("singularity", 5.0)
    m = r.metrics
    tr = r.trace
    assert m.min_manipulability < 0.005  # it did reach the singular region
    assert np.all(np.abs(tr.tau) <= TAU_MAX + 1e-9) and m.solver_failures == 0
    # bounded accelerations: torque changes stay moderate; tracking continues in the
    # non-singular directions (bounded error), unlike the run without the handling
    none = go("singularity", 5.0, overrides=["avoidance.singularity.enabled=false"])
    err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
    err_none = np.linalg.norm(none.trace.ee_pos - none.trace.ee_target, axis=1)
    print(f"\nsingularity: max Δτ {m.max_dtau:.2f} (without {none.metrics.max_dtau:.2f}) Nm, "
          f"max EE error {err.max() * 1e3:.1f} mm (without {err_none.max() * 1e3:.1f} mm)")
    assert m.max_dtau < 10.0 < none.metrics.max_dtau
    assert err.max() < 0.06


@pytest.mark.slow
def test_swap3_scenario_first_transitions():
    c = go("swap3", 7.0)
    a = go("swap3", 7.0, abrupt=True)
    print(f"\nswap3 (0-7 s): max Δτ continuous {c.metrics.max_dtau:.4f}, abrupt "
          f"{a.metrics.max_dtau:.4f} Nm")
    assert a.metrics.max_dtau >= 10 * c.metrics.max_dtau
    assert a.metrics.max_dtau > 5.0  # the abrupt swap shows the torque jumps
    kinds = [e.kind for e in c.trace.events]
    assert kinds.count("transition_end") == 1 and kinds.count("transition_start") == 2
