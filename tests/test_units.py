"""Unit tests of the small pieces that had none: the QP backends (against scipy's trust-constr,
an independent solver), the metrics (on a hand-built trace), the trajectories (derivatives by
finite differences, end conditions)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from hqp_bench.runs.metrics import compute
from hqp_bench.qp.backends import BACKENDS, INF_BOUND, backend_names, make_backend
from hqp_bench.signals.trace import Trace
from hqp_bench.trajectory import Ellipse, Hold, Quintic, quintic_scaling

RNG = np.random.default_rng(7)


# ------------------------------------------------------------------ QP backends
def _random_qp(n: int, m: int, n_eq: int):
    A = RNG.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)
    g = RNG.normal(size=n)
    G = RNG.normal(size=(m, n))
    x0 = RNG.normal(size=n)  # a feasible point
    r = G @ x0
    lo = r - RNG.uniform(0.0, 1.0, m)
    hi = r + RNG.uniform(0.0, 1.0, m)
    lo[:n_eq] = hi[:n_eq] = r[:n_eq]
    hi[n_eq:n_eq + 2] = 2 * INF_BOUND  # one-sided rows
    return H, g, G, lo, hi


def _reference(H, g, G, lo, hi):
    """The same QP by scipy's trust-constr (an independent solver)."""
    lo2 = np.where(lo <= -INF_BOUND, -np.inf, lo)
    hi2 = np.where(hi >= INF_BOUND, np.inf, hi)
    res = minimize(lambda x: 0.5 * x @ H @ x + g @ x, np.zeros(len(g)), jac=lambda x: H @ x + g,
                   hess=lambda x: H, constraints=[LinearConstraint(G, lo2, hi2)],
                   method="trust-constr", options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
    return res.x


@pytest.mark.parametrize("name", backend_names())
def test_backend_solves_random_qps_like_an_independent_solver(name):
    backend = make_backend(name)
    assert backend.name == name and name in BACKENDS
    for k in range(6):
        H, g, G, lo, hi = _random_qp(6, 8, n_eq=k % 3)
        res = backend.solve(("t", k), H, g, G, lo, hi, warm=False)
        assert res.ok and res.x is not None
        ref = _reference(H, g, G, lo, hi)
        assert np.allclose(res.x, ref, atol=1e-5), (res.x, ref)
        r = G @ res.x
        assert np.all(r >= lo - 1e-7) and np.all(r <= hi + 1e-7)


@pytest.mark.parametrize("name", backend_names())
def test_backend_reports_an_infeasible_qp(name):
    n = 3
    H, g = np.eye(n), np.zeros(n)
    G = np.vstack([np.eye(n)[0], np.eye(n)[0]])
    lo, hi = np.array([1.0, -3.0]), np.array([2.0, -2.0])  # x0 in [1, 2] and in [-3, -2]
    res = make_backend(name).solve(("inf",), H, g, G, lo, hi, warm=False)
    assert not res.ok


def test_unknown_backend_lists_the_registered_ones():
    with pytest.raises(ValueError, match="choose one of proxsuite, quadprog"):
        make_backend("gurobi")


# ------------------------------------------------------------------ metrics
def _trace(N: int = 5) -> Trace:
    tr = Trace(["j1", "j2"], ["a", "b"], capacity=N + 3, dt=0.001)
    tr.tau[:N] = [[0.0, 1.0], [0.5, 1.0], [0.5, -2.0], [0.4, -2.0], [0.4, -2.5]]
    tr.q[:N] = [[0.0, 0.1], [0.1, 0.1], [0.2, 0.1], [0.1, 0.1], [0.0, -0.3]]
    tr.solve_time[:N] = [1e-4, 2e-4, 6e-4, 3e-4, 4e-4]
    tr.n_qp[:N] = [2, 3, 3, 2, 2]
    tr.task_error[:N, 0] = [3.0, 4.0, np.nan, np.nan, np.nan]  # task a in use for two ticks
    tr.fallback[:N] = [False, False, True, False, False]
    tr.saturated[:N] = [False, True, True, False, False]
    tr.min_obstacle_distance[:N] = [np.nan, 0.3, 0.2, np.nan, 0.25]
    tr.n_ticks = N
    return tr


def test_metrics_of_a_hand_built_trace():
    m = compute(_trace(), soft_limits=(np.array([-1.0, -0.2]), np.array([0.15, 1.0])))
    assert m.ticks == 5 and m.duration == pytest.approx(0.005)
    assert m.max_dtau == pytest.approx(3.0) and m.max_dtau_per_joint == pytest.approx([0.5, 3.0])
    assert m.max_torque_rate_per_joint == pytest.approx([500.0, 3000.0])
    assert m.peak_torque_per_joint == pytest.approx([0.5, 2.5])
    assert m.tracking_rms == {"a": pytest.approx(np.sqrt(12.5))}  # b never in use: absent
    assert m.min_obstacle_distance == pytest.approx(0.2) and np.isnan(m.min_manipulability)
    assert m.max_joint_excursion_deg == pytest.approx(np.degrees([0.05, 0.1]))
    assert m.max_abs_q_deg == pytest.approx(np.degrees([0.2, 0.3]))
    assert m.qp_per_tick_mean == pytest.approx(2.4) and m.qp_per_tick_max == 3
    assert m.tick_mean_s == pytest.approx(3.2e-4) and m.tick_p50_s == pytest.approx(3e-4)
    assert m.tick_max_s == pytest.approx(6e-4) and m.over_budget_share == pytest.approx(0.2)
    assert m.solver_failures == 1 and m.saturated_ticks == 2 and m.events == 0


def test_metrics_without_soft_limits_report_no_excursion():
    assert compute(_trace()).max_joint_excursion_deg == [0.0, 0.0]


# ------------------------------------------------------------------ trajectories
def _check_derivatives(traj, ts, h=1e-6, tol=1e-5):
    for t in ts:
        p, v, a = traj.sample(t)
        pp, vp, _ = traj.sample(t + h)
        pm, vm, _ = traj.sample(t - h)
        assert np.allclose((pp - pm) / (2 * h), v, atol=tol * (1 + np.abs(v).max()))
        assert np.allclose((vp - vm) / (2 * h), a, atol=tol * (1 + np.abs(a).max()))


def test_quintic_scaling_is_minimum_jerk_with_rest_at_both_ends():
    for t0, d in ((0.0, 1.0), (0.5, 2.0)):
        assert quintic_scaling(t0, t0, d) == (0.0, 0.0, 0.0)
        assert quintic_scaling(t0 + d, t0, d) == (1.0, 0.0, 0.0)
        s, sd, sdd = quintic_scaling(t0 + d / 2, t0, d)
        assert s == pytest.approx(0.5) and sd == pytest.approx(1.875 / d) and sdd == pytest.approx(0.0)
    assert quintic_scaling(1.0, 0.0, 0.0) == (1.0, 0.0, 0.0)  # zero duration: a step


def test_quintic_trajectory_reaches_its_offset_smoothly():
    q = Quintic(np.array([0.1, -0.2, 0.3]), 0.5, 2.0)
    assert q.dim == 3
    assert np.allclose(q.sample(0.0)[0], 0.0) and np.allclose(q.sample(3.0)[0], [0.1, -0.2, 0.3])
    _check_derivatives(q, np.linspace(0.55, 2.45, 9))


def test_ellipse_starts_at_rest_at_the_origin_and_stays_on_its_ellipse():
    u, v = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    e = Ellipse(0.2, 0.1, u, v, period=4.0, t0=0.5, ramp=1.0)
    p, vel, acc = e.sample(0.5)
    assert np.allclose(p, 0.0) and np.allclose(vel, 0.0) and np.allclose(acc, 0.0)
    for t in np.linspace(0.0, 10.0, 41):
        x = e.sample(t)[0]
        assert ((x[0] + 0.2) / 0.2) ** 2 + (x[1] / 0.1) ** 2 == pytest.approx(1.0) and x[2] == 0.0
    _check_derivatives(e, [0.7, 1.2, 1.49, 1.51, 3.0, 7.3])
    assert np.linalg.norm(e.sample(5.0)[1]) > 0  # moving at constant angular speed after the ramp


def test_hold_is_zero_and_its_arrays_are_independent():
    h = Hold(4)
    p, v, a = h.sample(1.0)
    assert p.shape == (4,) and not (p.any() or v.any() or a.any())
    p[0] = 1.0
    assert not v.any() and not h.sample(2.0)[0].any()
