"""Strict JSON for every ``--json`` output (report, bench, compare, ...).

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which is not JSON (RFC
8259): ``jq``, browsers and strict parsers reject the file. Here every non-finite float becomes
``null``, numpy scalars and arrays become plain numbers and lists, and the result is written with
``allow_nan=False``, so a non-finite value that slipped through fails loudly instead of
producing an unreadable file.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["strict", "dumps"]


def strict(x: Any) -> Any:
    """``x`` with NaN/inf -> None, numpy values -> Python ones, tuples/sets -> lists."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return strict(x.tolist())
    if isinstance(x, dict):
        return {str(k) if not isinstance(k, str) else k: strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, set, frozenset)):
        return [strict(v) for v in x]
    return str(x)


def dumps(x: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` of :func:`strict` ``(x)``, refusing NaN (``allow_nan=False``)."""
    return json.dumps(strict(x), allow_nan=False, **kwargs)
