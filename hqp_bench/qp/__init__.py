"""The strict hierarchical QP (eqs. 5, 8): the solver object (:mod:`.hqp`), the problem types
(:mod:`.problem`), the cores and their fallback chain (:mod:`.cores`: the numpy reference
:mod:`.reference` with :mod:`.factorise` and :mod:`.level_qp`; the compiled :mod:`.compiled`,
whose code is :mod:`hqp_bench.kernels`), the reference damping (:mod:`.damping`) and the QP
backends (:mod:`.backends`, one registry).

Imports nothing on purpose: the modules are imported where they are needed.
"""
