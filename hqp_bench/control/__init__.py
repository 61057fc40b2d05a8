"""Control: the controller that owns the stack and runs the transitions (:mod:`.controller`),
the stack edits it shares with scenario validation (:mod:`.stack_edits`). Its ``Event`` lives in
:mod:`hqp_bench.signals.events`, below every reader of a run.

Imports nothing on purpose.
"""
