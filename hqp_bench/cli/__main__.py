"""``python -m hqp_bench.cli ...``: the ``hqp-bench`` command."""

import sys

from hqp_bench.cli.app import main

sys.exit(main())
