"""Two numpy idioms of the 2 kHz path, written once (numpy's Python wrappers around
``np.clip`` and ``ndarray.all`` cost microseconds per call at these sizes)."""

from __future__ import annotations

import math

import numpy as np


def all_finite(*arrays: np.ndarray) -> bool:
    """True if every element of every array is finite.

    One sum per array answers the common case (a finite sum means finite elements); only when
    the sum is not finite — a NaN or ±inf, or finite values that overflow when added — does the
    element-wise test decide.
    """
    total = 0.0
    for a in arrays:
        total += np.add.reduce(a, axis=None)
    if math.isfinite(total):
        return True
    return all(bool(np.isfinite(a).all()) for a in arrays)


def clip_into(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float,
              out: np.ndarray) -> np.ndarray:
    """``np.clip(x, lo, hi, out=out)`` for ``lo <= hi``, without its wrapper."""
    np.minimum(x, hi, out=out)
    return np.maximum(out, lo, out=out)
