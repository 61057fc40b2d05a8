"""Make ``hqp_bench`` and the test helpers importable without installing the package."""

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)

try:
    import hqp_bench  # noqa: F401
except ImportError:
    sys.path.insert(0, _ROOT)

if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
