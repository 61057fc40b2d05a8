"""The strict hierarchical QP (eqs. 5, 8): levels and the cascade (:mod:`.hqp`, the numpy
reference core and the facade of the compiled core, whose code is :mod:`hqp_bench.kernels`),
the reference damping (:mod:`.damping`) and the QP backends (:mod:`.backends`, one registry).

Imports nothing on purpose: the modules are imported where they are needed.
"""
