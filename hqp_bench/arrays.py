"""Three numpy idioms of the 2 kHz path, written once (numpy's Python wrappers around
``np.clip``, ``ndarray.all`` and ``ndarray.any`` cost microseconds per call at these sizes)."""

from __future__ import annotations

import math

import numpy as np


def all_finite(*arrays: np.ndarray) -> bool:
    """True if every element of every array is finite.

    One number per array answers the common case: ``x·x`` for a vector (finite only if
    every element is: an inf or a NaN makes it inf or NaN), the sum for other shapes. Only
    when that is not finite (a NaN or ±inf, or finite values whose squares or sum overflow)
    does the element-wise test decide. A dot product costs about half of numpy's reduction.
    """
    total = 0.0
    for a in arrays:
        total += a @ a if a.ndim == 1 else np.add.reduce(a, axis=None)
    if math.isfinite(total):
        return True
    return all(bool(np.isfinite(a).all()) for a in arrays)


def any_true(mask: np.ndarray) -> bool:
    """``mask.any()`` for a boolean array, without the reduction's wrapper."""
    return bool(np.count_nonzero(mask))


def clip_into(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float,
              out: np.ndarray) -> np.ndarray:
    """``np.clip(x, lo, hi, out=out)`` for ``lo <= hi``, without its wrapper."""
    np.minimum(x, hi, out=out)
    return np.maximum(out, lo, out=out)
