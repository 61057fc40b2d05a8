"""The ``hqp-bench`` command line: one module per command (its arguments and what it does),
:mod:`.app` for the parser and the dispatch (the console script ``hqp-bench`` is
``hqp_bench.cli.app:main``); the exit codes are :mod:`hqp_bench.exits` (the runs use them too).

Exit codes: 0 ok, 1 a run (or comparison) failed, 2 bad input (scenario, file, option),
130 interrupted (Ctrl-C / SIGTERM). ``python -m hqp_bench.cli`` runs the command too.
"""
