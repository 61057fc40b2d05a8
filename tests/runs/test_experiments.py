"""Acceptance of the shipped scenarios (shortened versions; `make run` runs them in full)."""

import numpy as np
import pytest

from hqp_bench.runs.report import direction_reversals as reversals
from hqp_bench.model.robot import RobotModel
from hqp_bench.runs.runner import run_scenario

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


def test_reversals_counts_direction_changes_above_the_tolerance():
    assert reversals(np.array([1.0, 0.5, 0.0, 0.5, 1.0])) == 1
    assert reversals(np.array([1.0, 0.0, 1.0, 0.0, 1.0])) == 3
    assert reversals(1.0 + 4e-4 * np.sin(np.arange(100.0))) == 0  # jitter below 1e-3
    assert reversals(np.array([np.nan, 1.0, 0.0, np.nan, 1.0])) == 1  # gaps (task not in use)


@pytest.mark.slow
def test_obstacle_scenario_targets():
    """Issue 13's targets on the shipped scenario, run in full as `make run` runs it."""
    with_a = go("obstacle", None)
    tr, m = with_a.trace, with_a.metrics
    t = tr.t - tr.t[0]
    err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
    excursion = np.degrees(np.abs(tr.q - tr.q[0]).max())
    first = [e.detail for e in tr.events if e.kind == "task_inserted" and e.detail.startswith("obstacle:")]
    print(f"\nobstacle: final EE error {err[-1] * 1e3:.3f} mm, min distance "
          f"{m.min_obstacle_distance * 100:.2f} cm, max joint excursion {excursion:.1f}°, "
          f"max Δτ {m.max_dtau:.4f} Nm, rows {first}")
    assert tr.min_obstacle_distance[0] > 0.20  # every pair starts outside d_ref + α
    assert np.all(tr.column("obstacles")[t < 0.2] == 0.0)
    assert first and first[0].startswith("obstacle:link3_")  # the elbow approaches first
    assert err[-1] <= 1e-3
    assert m.min_obstacle_distance > 0.16
    assert excursion <= 45.0
    assert m.max_dtau <= 0.1 and m.solver_failures == 0
    without = go("obstacle", 3.6, overrides=["avoidance.obstacles.enabled=false"])
    print(f"without avoidance: min distance {without.metrics.min_obstacle_distance * 100:.2f} cm")
    assert without.metrics.min_obstacle_distance <= 0.005  # the same move collides


@pytest.mark.slow
def test_singularity_scenario_targets():
    """Issue 13's targets on the shipped scenario, run in full as `make run` runs it."""
    r = go("singularity", None)
    m, tr = r.metrics, r.trace
    beta = tr.column("ee:singular")
    peak = np.abs(tr.tau).max(axis=0) / TAU_MAX
    err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
    print(f"\nsingularity: β reversals {reversals(beta)}, min β {beta.min():.3f}, max Δτ "
          f"{m.max_dtau:.4f} Nm, peak |τ|/limit {peak.max():.3f}, max EE error {err.max() * 1e3:.1f} mm")
    assert beta.min() < 0.5  # the singular direction was (partly) removed ...
    assert err.max() > 0.01  # ... and is not tracked while it is
    assert reversals(beta) <= 4
    assert m.max_dtau <= 0.1
    assert peak.max() <= 0.95
    assert m.solver_failures == 0
    none = go("singularity", None, overrides=["avoidance.singularity.enabled=false"])
    err_none = np.linalg.norm(none.trace.ee_pos - none.trace.ee_target, axis=1)
    print(f"without handling: max EE error {err_none.max() * 1e3:.0f} mm, max Δτ "
          f"{none.metrics.max_dtau:.1f} Nm, min w {none.metrics.min_manipulability:.4f}")
    assert err_none.max() > 0.1  # tracking is lost ...
    assert np.any(np.abs(none.trace.tau) >= TAU_MAX - 1e-9)  # ... and the torques saturate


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
    # the paper's claim: without the transition the robot powers off, with it it does not
    rx, m = a.metrics.reflex, c.metrics
    assert rx["kind"] == "torque_rate" and rx["limit"] == 1000.0 and rx["value"] > 1000.0
    assert rx["joint"] == "joint4" and a.metrics.powered_off_at == pytest.approx(6.0005)
    assert m.reflex is None and m.powered_off_at is None and m.torque_rate_fraction <= 0.5


# ------------------------------------------------------------------ the second arm (iiwa14)
# Issue 32: the four experiments on the KUKA LBR iiwa 14-like arm (scenarios/iiwa14/), with
# the same pass/fail picture as on the Panda and max Δτ <= 0.1 Nm per tick when continuous.


@pytest.mark.slow
def test_iiwa14_swap3_continuous_trips_nothing_abrupt_powers_off():
    c = go("iiwa14/swap3", 7.0)
    a = go("iiwa14/swap3", 7.0, abrupt=True)
    assert c.trace.meta["robot"] == "iiwa14" and c.trace.meta["drives"]["torque_rate"] is None
    print(f"\niiwa14 swap3 (0-7 s): max Δτ continuous {c.metrics.max_dtau:.4f}, abrupt "
          f"{a.metrics.max_dtau:.4f} Nm; abrupt reflex {a.metrics.reflex}")
    assert c.metrics.max_dtau <= 0.1 and c.metrics.reflex is None
    assert a.metrics.max_dtau > 10.0
    # no torque-rate limit is published for the iiwa: its abrupt swap at 6 s powers it off
    # through the velocity reflex a few ticks later
    rx = a.metrics.reflex
    assert rx["kind"] == "velocity" and 6.0 < rx["t"] < 6.1 and rx["value"] > rx["limit"]


@pytest.mark.slow
def test_iiwa14_joint_limit_and_obstacle():
    q1 = lambda r: np.degrees(np.abs(r.trace.q[:, 0]).max())  # noqa: E731
    jl = go("iiwa14/joint_limit", 3.6)
    jl_a = go("iiwa14/joint_limit", 3.6, abrupt=True)
    jl_none = go("iiwa14/joint_limit", 3.6, overrides=["avoidance.joint_limits.enabled=false"])
    assert q1(jl) <= 10.0 and q1(jl_a) <= 10.0 and q1(jl_none) > 10.0
    assert jl.metrics.max_dtau <= 0.1 and jl_a.metrics.max_dtau > 10 * jl.metrics.max_dtau
    ob = go("iiwa14/obstacle", None)
    tr, m = ob.trace, ob.metrics
    err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
    print(f"\niiwa14: joint_limit max |q1| {q1(jl):.2f}° ({q1(jl_none):.2f}° without), max Δτ "
          f"{jl.metrics.max_dtau:.4f} Nm; obstacle min distance "
          f"{m.min_obstacle_distance * 100:.2f} cm, max Δτ {m.max_dtau:.4f} Nm")
    assert tr.min_obstacle_distance[0] > 0.20 and m.min_obstacle_distance > 0.16
    assert err[-1] <= 1e-3 and m.max_dtau <= 0.1 and m.reflex is None
    without = go("iiwa14/obstacle", 3.6, overrides=["avoidance.obstacles.enabled=false"])
    assert without.metrics.min_obstacle_distance <= 0.005  # the same move collides


@pytest.mark.slow
def test_iiwa14_singularity():
    r = go("iiwa14/singularity", None)
    m, tr = r.metrics, r.trace
    beta = tr.column("ee:singular")
    peak = np.abs(tr.tau).max(axis=0) / np.array(tr.meta["drives"]["torque"])
    print(f"\niiwa14 singularity: min β {beta.min():.3f}, max Δτ {m.max_dtau:.4f} Nm, peak "
          f"|τ|/limit {peak.max():.3f}")
    assert beta.min() < 0.5 and reversals(beta) <= 4
    assert m.max_dtau <= 0.1 and peak.max() <= 0.95 and m.reflex is None
    # without the handling the arm runs into the singularity and powers off
    none = go("iiwa14/singularity", 6.0, overrides=["avoidance.singularity.enabled=false"])
    assert none.metrics.reflex is not None


def test_experiments_on_the_iiwa14_are_its_shipped_variants():
    from hqp_bench.runs.report import EXPERIMENTS, experiments_on
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    runs = experiments_on("iiwa14")
    assert [r[0] for r in runs] == [r[0] for r in EXPERIMENTS]  # the same labels
    for label, scen, abrupt, overrides in runs:
        assert scen.startswith("iiwa14/")
        sc = load_scenario(resolve_scenario(scen), overrides)
        assert sc.model_path.name == "iiwa14.xml" and sc.drive_limits.reflexes == ("velocity",)
    assert experiments_on("panda") == EXPERIMENTS
