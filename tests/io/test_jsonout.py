"""Strict JSON for --json outputs: non-finite numbers become null, numpy values plain ones."""

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hqp_bench.io.jsonout import dumps, strict


def _no_constant(name):
    raise ValueError(f"not JSON: {name}")


def test_nan_and_inf_become_null_and_numpy_becomes_plain():
    x = {"a": float("nan"), "b": [math.inf, -math.inf, 1.5], "c": np.float32(np.nan),
         "d": np.array([1.0, np.nan]), "e": np.int64(3), "f": (1, 2), "g": np.bool_(True),
         "h": None, "i": "NaN", 7: {"deep": [np.float64(-np.inf)]}}
    out = json.loads(dumps(x), parse_constant=_no_constant)
    assert out == {"a": None, "b": [None, None, 1.5], "c": None, "d": [1.0, None], "e": 3,
                   "f": [1, 2], "g": True, "h": None, "i": "NaN", "7": {"deep": [None]}}
    assert type(out["e"]) is int


def test_python_json_would_not_be_strict():
    """The reason for the module: json.dumps writes NaN, which a strict parser refuses."""
    with pytest.raises(ValueError):
        json.loads(json.dumps({"a": math.nan}), parse_constant=_no_constant)


@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                    lambda c: st.lists(c) | st.dictionaries(st.text(), c), max_leaves=20))
def test_any_nested_value_gives_strict_json_and_keeps_finite_values(x):
    back = json.loads(dumps(x), parse_constant=_no_constant)

    def same(a, b):
        if isinstance(a, float) and not math.isfinite(a):
            return b is None
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return len(a) == len(b) and all(same(u, v) for u, v in zip(a, b))
        return a == b and type(a) is type(b)

    assert same(x, back)
    assert strict(back) == back
