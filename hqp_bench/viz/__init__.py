"""Viewing runs in Rerun: a recording of finished runs with a blueprint (:mod:`.view`) and the
live stream of a running one (:mod:`.live`). Both only listen.

Imports nothing on purpose (rerun loads with the module that needs it).
"""
