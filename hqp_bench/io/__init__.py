"""Files in and out: the MCAP recording and its reader (:mod:`.record`), the golden traces and
their comparison (:mod:`.compare`; the golden cases, which run scenarios, are
:mod:`hqp_bench.runs.golden`), strict JSON for every ``--json``
(:mod:`.jsonout`).

Imports nothing on purpose: reading a recording passes through here.
"""
