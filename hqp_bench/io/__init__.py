"""Files in and out: the MCAP recording and its reader (:mod:`.record`), the golden traces and
their comparison (:mod:`.compare`, :mod:`.golden`), strict JSON for every ``--json``
(:mod:`.jsonout`).

Imports nothing on purpose: reading a recording passes through here.
"""
