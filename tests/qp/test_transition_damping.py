"""Damped least squares in a transition's cascades near a rank loss (:mod:`hqp_bench.qp.damping`;
docs/transitions.md, "Damping near a rank loss").

Checked against an independent formulation: a damped level is the least-squares problem with the
damping rows ``λ_i v_iᵀ`` appended (numpy's lstsq, or scipy's bounded least squares when hard
rows bind), on levels made singular on purpose; the compiled kernel against the numpy core; and
the properties that make it safe: bounded near σ → 0, continuous, exact at w = 1, at s = 0 and
s = 1, and outside the band.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from hqp_bench.kernels import build as core
from hqp_bench.qp.damping import (BAND, LAMBDA_MAX, NO_DAMPING, TransitionDamping, damping_squares,
                                  withheld)
from hqp_bench.qp.hqp import HierarchicalQP, HQPProblem, Level
from hqp_bench.transition.program_solver import ProgramSolver
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import Entry, widened_hard

N = 7


def _near_singular(rng: np.random.Generator, m: int, sigma_min: float) -> np.ndarray:
    """An m x N matrix with singular values 1 ... and a smallest one of ``sigma_min``."""
    U, _ = np.linalg.qr(rng.normal(size=(m, m)))
    V, _ = np.linalg.qr(rng.normal(size=(N, N)))
    s = np.linspace(1.0, 0.5, m)
    s[-1] = sigma_min
    return (U * s) @ V[:, :m].T


def _damped_reference(A: np.ndarray, b: np.ndarray, strength: float, band: float,
                      bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """min ||A x - b||² + Σ λ_i² (v_iᵀ x)², with ``lo <= x <= hi`` if given, as one augmented
    least-squares problem (independent of HierarchicalQP), then the minimum-norm point."""
    _, s, Vt = np.linalg.svd(A)
    lam2 = damping_squares(s, strength, band)
    rows = np.sqrt(lam2)[:, None] * Vt[: s.size]
    K = np.vstack([A, rows])
    rhs = np.concatenate([b, np.zeros(s.size)])
    if bounds is None:
        return np.linalg.lstsq(K, rhs, rcond=None)[0]
    return lsq_linear(K, rhs, bounds=bounds, method="bvls", tol=1e-14).x


def test_damping_profile() -> None:
    """λ² is Λ² at σ = 0, falls smoothly to 0 at ε = band · max(1, σ_max), 0 above; Λ² fades
    with the weight and vanishes at w = 1."""
    d = TransitionDamping()
    assert (d.lambda_max, d.band) == (LAMBDA_MAX, BAND)
    assert d.strength(1.0) == 0.0 and d.strength(1.5) == 0.0
    assert d.strength(0.0) == pytest.approx(LAMBDA_MAX**2)
    assert d.strength(0.75) == pytest.approx(0.25 * LAMBDA_MAX**2)
    assert NO_DAMPING.strength(0.0) == 0.0
    sigma = np.array([2.0, 0.2, 0.1 - 1e-12, 0.05, 1e-9])  # ε = 0.05 · 2 = 0.1
    lam2 = damping_squares(sigma, 1.0, 0.05)
    assert lam2[0] == lam2[1] == 0.0
    assert lam2[2] == pytest.approx(0.0, abs=1e-20)  # continuous at ε
    assert lam2[3] == pytest.approx((1 - 0.25) ** 2)
    assert lam2[4] == pytest.approx(1.0)
    assert withheld(sigma, lam2) == pytest.approx(1.0)
    assert withheld(sigma[:2], lam2[:2]) == 0.0
    with pytest.raises(ValueError, match="lambda_max"):
        TransitionDamping(-1.0)
    with pytest.raises(ValueError, match="band"):
        TransitionDamping(0.1, 0.0)


def test_blend_profile() -> None:
    """The blended cascade's Λ² = λ_max² · 4 s (1 - s): none at the ends of a transition (the old
    and the new stack are exact), λ_max² halfway, symmetric."""
    d = TransitionDamping()
    assert d.blend_strength(0.0) == d.blend_strength(1.0) == 0.0
    assert d.blend_strength(-0.1) == d.blend_strength(1.1) == 0.0
    assert d.blend_strength(0.5) == pytest.approx(LAMBDA_MAX**2)
    assert d.blend_strength(0.2) == pytest.approx(d.blend_strength(0.8))
    assert d.blend_strength(1e-6) == pytest.approx(4e-6 * LAMBDA_MAX**2)
    assert NO_DAMPING.blend_strength(0.5) == 0.0


@pytest.mark.parametrize("core_name", ["reference", "compiled"])
def test_a_blended_cascade_is_damped_by_its_own_strength(core_name: str) -> None:
    """A cascade of weight 1 (the blended one) takes ``blend_damping`` as its Λ², whatever the
    reference damping: the augmented least squares; with 0 the exact solution."""
    rng = np.random.default_rng(5)
    A = _near_singular(rng, 5, 1e-3)
    b = rng.normal(size=5)
    band = 0.1
    hqp = HierarchicalQP(N, core=core_name)
    box = Level(np.eye(N), -1e9 * np.ones(N), 1e9 * np.ones(N))  # never binds
    xs = {}
    for strength in (0.0, 0.02):
        state = _solve_spec(hqp, box, lambda name: Level(A, b, b), (Entry("L0"),),
                            TransitionDamping(0.7, band), strength)
        assert state.ok and (state.withheld > 0.0) == (strength > 0.0)
        xs[strength] = state.x
    np.testing.assert_allclose(xs[0.02], _damped_reference(A, b, 0.02, band), atol=1e-10)
    np.testing.assert_allclose(xs[0.0], np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-9)


def test_outside_the_band_the_kernel_takes_the_exact_path() -> None:
    """Away from a rank loss the compiled kernel proves by its QR that no direction is in the
    band (σ_min >= 1 / ||R⁻¹||_F >= ε) and solves as without damping: bit for bit the same q̈,
    nothing withheld."""
    rng = np.random.default_rng(9)
    levels = [Level(_near_singular(rng, 3, 0.5), *(2 * [rng.normal(size=3)])),
              Level(_near_singular(rng, 3, 0.6), *(2 * [rng.normal(size=3)]))]
    by_name = {f"L{i}": lvl for i, lvl in enumerate(levels)}
    box = Level(np.eye(N), -1e9 * np.ones(N), 1e9 * np.ones(N))
    hqp = HierarchicalQP(N, core="compiled")
    xs = []
    for strength in (0.0, LAMBDA_MAX**2):
        state = _solve_spec(hqp, box, by_name.__getitem__, tuple(Entry(n) for n in by_name),
                            TransitionDamping(), strength)
        assert state.ok and state.withheld == 0.0
        xs.append(state.x.copy())
    assert np.array_equal(xs[0], xs[1])


@settings(max_examples=100, deadline=None)
@given(sigma=st.floats(1e-12, 0.5), lam=st.floats(0.01, 1.0))
def test_a_damped_step_is_bounded(sigma: float, lam: float) -> None:
    """The damped step σ / (σ² + λ²) is at most max(1 / (1.5 Λ), 2 / ε) for every σ > 0 (the
    exact 1 / σ is unbounded): below ε / 2, λ² >= (3/4)² Λ²; above, 1 / σ <= 2 / ε. Outside
    the band it is the exact step."""
    eps = BAND  # σ_max = 1
    lam2 = float(damping_squares(np.array([1.0, sigma]), lam * lam, BAND)[1])
    step = sigma / (sigma * sigma + lam2)
    assert step <= max(1.0 / (1.5 * lam), 2.0 / eps) * (1 + 1e-12)
    if sigma >= eps:
        assert lam2 == 0.0 and step == pytest.approx(1.0 / sigma)


@pytest.mark.parametrize("sigma_min", [1e-5, 1e-3, 0.02, 0.3])
@pytest.mark.parametrize("core_name", ["reference", "compiled"])
def test_a_damped_level_is_the_augmented_least_squares(sigma_min: float, core_name: str) -> None:
    """One equality level, no hard rows: the closed form of a damped cascade is the augmented
    least squares; outside the band (σ_min = 0.3) it is the exact minimum-norm solution."""
    rng = np.random.default_rng(3)
    A = _near_singular(rng, 5, sigma_min)
    b = rng.normal(size=5)
    strength, band = 0.04, 0.1
    hqp = HierarchicalQP(N, core=core_name)
    x = _solve_one(hqp, [Level(A, b, b)], None, strength, band)
    expect = _damped_reference(A, b, strength, band)
    np.testing.assert_allclose(x, expect, atol=1e-10 * max(1.0, np.abs(expect).max()))
    exact = np.linalg.lstsq(A, b, rcond=None)[0]
    if sigma_min >= band:
        np.testing.assert_allclose(x, exact, atol=1e-10)
    # the damped step is bounded (test_a_damped_step_is_bounded; the other σ are >= 0.5)
    bound = max(1.0 / (1.5 * np.sqrt(strength)), 2.0 / band, 2.0) * np.linalg.norm(b)
    assert np.linalg.norm(x) <= bound
    if sigma_min <= 1e-5:
        assert np.linalg.norm(exact) > 100 * bound


@pytest.mark.parametrize("core_name", ["reference", "compiled"])
def test_a_damped_level_under_binding_hard_rows(core_name: str) -> None:
    """Hard rows that the damped closed form violates: the level QP with the damping rows, against
    scipy's bounded least squares of the augmented problem."""
    rng = np.random.default_rng(8)
    A = _near_singular(rng, 4, 1e-3)
    b = rng.normal(0, 3.0, 4)
    strength, band = 0.04, 0.1
    free = _damped_reference(A, b, strength, band)
    limit = 0.5 * np.abs(free).max()  # cut the damped optimum: some bounds bind
    hard = Level(np.eye(N), -limit * np.ones(N), limit * np.ones(N))
    hqp = HierarchicalQP(N, core=core_name)
    x = _solve_one(hqp, [Level(A, b, b)], hard, strength, band)
    expect = _damped_reference(A, b, strength, band, (-limit * np.ones(N), limit * np.ones(N)))
    assert np.abs(expect).max() == pytest.approx(limit)  # the bounds bind
    np.testing.assert_allclose(x, expect, atol=1e-7 * max(1.0, np.abs(expect).max()))


def _solve_spec(hqp: HierarchicalQP, hard: Level, level: Callable[[str], Level], spec,
                damping: TransitionDamping, blend_damping: float):
    """The cascade ``spec`` as the applied (weight 1) cascade of a tick whose blended cascade
    is damped by ``Λ² = blend_damping``, by the core of ``hqp``: the compiled core's tick
    program, the reference core's CascadeSolver."""
    if hqp.core == "compiled":
        tick = ProgramSolver(hqp, hard, level, damping, blend_damping).solve(lambda b: [spec])
        assert tick.by_program
        return tick.states[0]
    cs = CascadeSolver(hqp, hard, lambda e: level(e.task), damping=damping,
                       blend_damping=blend_damping)
    return cs.solve(spec, "main")


def _solve_one(hqp: HierarchicalQP, levels: list[Level], hard: Level | None, strength: float,
               band: float) -> np.ndarray:
    """The cascade ``levels`` damped with ``Λ² = strength`` (one problem, the core of
    ``hqp``)."""
    state = hqp.solve_problem(HQPProblem(levels, hard, damping=strength, band=band))
    assert state.ok
    assert state.withheld > 0.0 or strength == 0.0 or _band_free(levels, band)
    return state.x


def _band_free(levels: list[Level], band: float) -> bool:
    """No singular value of the (first) level lies in the band (those below the rank tolerance
    are null directions, left to the lower levels undamped)."""
    s = np.linalg.svd(levels[0].A, compute_uv=False)
    s = s[s > 1e-9 * max(1.0, s.max())]
    return bool(s.min() >= band * max(1.0, s.max()))


def test_damping_is_continuous_through_a_rank_loss() -> None:
    """A level whose smallest singular value passes through 0 (a one-parameter family): the
    damped reference moves by O(step) per step, the exact one jumps by 1/σ."""
    rng = np.random.default_rng(12)
    U, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    V, _ = np.linalg.qr(rng.normal(size=(N, N)))
    b = rng.normal(size=4)
    hqp = HierarchicalQP(N, core="compiled")
    xs, exact = [], []
    for t in np.linspace(-0.02, 0.02, 81):
        s = np.array([1.0, 0.8, 0.6, t])  # σ_min = |t|, its direction flips sign at 0
        A = (U * s) @ V[:, :4].T
        xs.append(_solve_one(hqp, [Level(A, b, b)], None, 0.01, BAND))
        exact.append(np.linalg.lstsq(A, b, rcond=1e-12)[0])
    steps = np.abs(np.diff(xs, axis=0)).max(axis=1)
    jumps = np.abs(np.diff(exact, axis=0)).max(axis=1)
    assert steps.max() < 0.5 and jumps.max() > 100.0


def test_kernel_and_numpy_withhold_the_same() -> None:
    """The share of a step withheld, as the compiled kernel and the numpy core report it."""
    rng = np.random.default_rng(21)
    levels = [Level(_near_singular(rng, 3, 2e-3), *(2 * [rng.normal(size=3)])),
              Level(rng.normal(size=(3, N)), *(2 * [rng.normal(size=3)]))]
    out = {}
    for core_name in ("reference", "compiled"):
        hqp = HierarchicalQP(N, core=core_name)
        by_name = {f"L{i}": lvl for i, lvl in enumerate(levels)}
        box = Level(np.eye(N), -1e9 * np.ones(N), 1e9 * np.ones(N))  # never binds
        # (as a reference cascade of weight 0.25: its damping and widened hard rows)
        strength = TransitionDamping().strength(0.25)
        state = hqp.solve_problem(HQPProblem(by_name.values(), widened_hard(box, 0.25),
                                             damping=strength, band=TransitionDamping().band))
        out[core_name] = (state.x, state.withheld)
    assert core.load() is not None
    np.testing.assert_allclose(out["compiled"][0], out["reference"][0], atol=1e-9)
    assert out["compiled"][1] == pytest.approx(out["reference"][1], rel=1e-9)
    assert 0.0 < out["reference"][1] < 1.0
