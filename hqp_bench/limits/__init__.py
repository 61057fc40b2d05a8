"""Limits: the state-driven avoidance rows (paper Sec. IV), which are not tasks.

:mod:`hqp_bench.limits.avoidance` holds the base class (:class:`AvoidanceSource`) and the
registry (``AVOIDANCE_KINDS``); every module named in :data:`AVOIDANCE_MODULES` defines one
avoidance kind and registers its spec. Importing this package registers them all.
"""

from importlib import import_module

#: the modules of the built-in avoidance kinds, in the order of the ``avoidance`` keys
AVOIDANCE_MODULES = ("joint_limit", "singularity", "obstacle")

for _name in AVOIDANCE_MODULES:
    import_module(f"hqp_bench.limits.{_name}")

__all__ = ["AVOIDANCE_MODULES"]
