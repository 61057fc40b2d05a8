"""Control: the controller that owns the stack and runs the transitions (:mod:`.controller`),
the stack edits it shares with scenario validation (:mod:`.stack_edits`) and the shared types
the readers need without the controller (:mod:`.events`: ``Event``).

Imports nothing on purpose: reading a recording passes through here for ``Event`` alone.
"""
