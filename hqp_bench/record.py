"""The public way to read a run, ``from hqp_bench.record import load``, and to write one
(``write_mcap``, ``recording``): the names of :mod:`hqp_bench.io.record`, where the MCAP writer
and reader live, re-exported (this module adds nothing and imports nothing else).
"""

from hqp_bench.io.record import *  # noqa: F401,F403  (the public names, __all__)
from hqp_bench.io.record import __all__  # noqa: F401
