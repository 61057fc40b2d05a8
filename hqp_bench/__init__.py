"""hqp-bench: strict hierarchical QP inverse-dynamics control with continuous task transitions.

Reference implementation of Kim et al., "Continuous Task Transition Approach for Robot
Controller based on Hierarchical Quadratic Programming", IEEE RA-L 2019.
"""

__version__ = "0.1.0"
