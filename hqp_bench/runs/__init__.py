"""Runs: the 2 kHz loop (:mod:`.sim`, filling a :class:`hqp_bench.signals.trace.Trace`), its
listeners and wall-clock pacing (:mod:`.listeners`, :mod:`.realtime`), headless runs of scenarios
(:mod:`.runner`), figures of merit and the experiments' report (:mod:`.metrics`,
:mod:`.report`), the benchmarks (:mod:`.bench`, :mod:`.scaling`, :mod:`.live_cost`), the golden
cases (:mod:`.golden`), the built-in demo
(:mod:`.demo`) and campaigns (:mod:`.sweep`).

Imports nothing on purpose.
"""
