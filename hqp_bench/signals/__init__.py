"""What a run records, below everything that produces or reads it: the list of recorded
signals (:mod:`.registry`), the per-tick record built from it (:mod:`.trace`: ``Trace``) and
the controller's events (:mod:`.events`: ``Event``).

A leaf layer: imports only numpy and the standard library, so the controller, the loop, the
recorder, the loader and the viewer all depend on it and it on none of them. Imports nothing
on purpose: reading a recording passes through here.
"""
