"""The loop's old import path, kept for ``from hqp_bench.sim import run`` (docs/scenarios.md
names it): the names of :mod:`hqp_bench.runs.sim`, re-exported (this module adds nothing).
"""

from hqp_bench.runs.sim import *  # noqa: F401,F403
