"""The old import path of :mod:`hqp_bench.scenario.build`, kept for ``from hqp_bench.build
import build`` (docs/scenarios.md names it): its names, re-exported (this module adds nothing).
"""

from hqp_bench.scenario.build import *  # noqa: F401,F403
