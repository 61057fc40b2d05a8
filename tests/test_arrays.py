"""The hot-path numpy idioms of ``hqp_bench.arrays`` against numpy's own functions."""

import numpy as np
import pytest

from hqp_bench.arrays import all_finite, any_true, clip_into


@pytest.mark.parametrize("arrays, expected", [
    ((np.zeros(7),), True),
    ((np.arange(7.0), np.ones(7)), True),
    ((np.array([1.0, np.nan]),), False),
    ((np.ones(3), np.array([np.inf, 1.0])), False),
    ((np.array([-np.inf, np.inf]),), False),  # the sum is NaN
    ((np.array([1e308, 1e308]), np.array([-1e308])), True),  # finite values whose sum overflows
    ((np.array([1e200, -3.0]),), True),
    ((np.array([np.inf, 0.0]), np.zeros(2)), False),
    ((np.array([np.nan, 1e200]),), False),
    ((np.array([[1.0, np.nan]]),), False),  # not a vector: numpy's sum
    ((np.r_[np.ones(64), np.nan],), False),  # longer than the dot's weights
    ((np.arange(5),), True),  # integers
    ((np.array([1.0, np.nan, 3.0, 4.0])[::2],), True),  # a strided view: 1.0 and 3.0
    ((np.array([1.0, 2.0, 3.0, np.inf])[::-1],), False),
    ((np.zeros((0,)),), True),
    ((np.ones((2, 3)),), True),
])
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")
def test_all_finite_matches_isfinite(arrays, expected):
    assert all_finite(*arrays) is expected
    assert expected == all(bool(np.isfinite(a).all()) for a in arrays)


def test_clip_into_matches_np_clip():
    rng = np.random.default_rng(0)
    x = rng.normal(size=50) * 10
    x[::7] = [np.inf, -np.inf, 1e30, -1e30, 0.0, 3.0, -3.0, 2.0][: len(x[::7])]
    lo, hi = -np.abs(rng.normal(size=50)), np.abs(rng.normal(size=50))
    out = np.empty(50)
    np.testing.assert_array_equal(clip_into(x, lo, hi, out=out), np.clip(x, lo, hi))
    y = x.copy()
    clip_into(y, -2.5, 2.5, out=y)  # in place, scalar bounds
    np.testing.assert_array_equal(y, np.clip(x, -2.5, 2.5))


def test_any_true_matches_ndarray_any():
    rng = np.random.default_rng(1)
    for size in (0, 1, 7, 40):
        for _ in range(10):
            mask = rng.random(size) < 0.1
            assert any_true(mask) is bool(mask.any())
