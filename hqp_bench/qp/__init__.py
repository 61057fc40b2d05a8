"""The strict hierarchical QP (eqs. 5, 8): levels and the cascade (:mod:`.hqp`, the numpy
reference core), the compiled core (:mod:`.core`, its numba kernel :mod:`._cascade_kernel`)
and the QP backends (:mod:`.backends`, one registry).

Imports nothing on purpose: the modules are imported where they are needed.
"""
