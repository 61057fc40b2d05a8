"""Three numpy idioms of the 2 kHz path, written once (numpy's Python wrappers around
``np.clip``, ``ndarray.all`` and ``ndarray.any`` cost microseconds per call at these sizes)."""

from __future__ import annotations

import math

import numpy as np


def all_finite(*arrays: np.ndarray) -> bool:
    """True if every element of every array is finite.

    One sum per array answers the common case (a finite sum means finite elements). A vector
    of up to 64 elements is summed as Python floats (``sum(a.tolist())``): in the 2 kHz loop,
    where the caches are cold, that costs about half of a dot product with ones and a quarter
    of numpy's reduction. Only when a sum is not finite — a NaN or ±inf, or finite values that
    overflow when added — does the element-wise test decide.
    """
    total = 0.0
    for a in arrays:
        if a.ndim == 1 and a.shape[0] <= 64:
            total += sum(a.tolist())
        else:
            total += np.add.reduce(a, axis=None)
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
