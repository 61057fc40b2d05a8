"""The numbers the kernels and the Python layer share: the kernel's status codes, the columns
of ``run_program``'s ``meta`` table, the first slots of its ``prm`` vector and the trajectory
kinds the row kernel evaluates itself.

numba freezes module-level integers into the code it compiles: a change here is a change of
a kernel file, and so of the build key (:func:`hqp_bench.kernels.build.build_key`), which
rebuilds the kernels. Plain Python, no numba.
"""

from __future__ import annotations

__all__ = ["SOLVED", "INFEASIBLE", "NUMERICAL", "NEED_REF", "UNSETTLED", "BAD_ROWS",
           "NON_FINITE", "META_COLUMNS", "meta_row", "PRM_RANK_TOL", "PRM_FEAS_TOL",
           "PRM_RELAX_TOL", "PRM_DAMPING", "PRM_BAND", "PRM_BLEND_DAMPING", "PRM_HEADER",
           "REF_GIVEN", "REF_HOLD", "REF_QUINTIC", "REF_ELLIPSE"]

# The compiled kernel's status codes (SOLVED / INFEASIBLE / NUMERICAL equal HQPStatus values);
# the kernel module reads them from here as compile-time constants.
SOLVED = 0
INFEASIBLE = 2
NUMERICAL = 3
NEED_REF = 10  # a blended level needs its offset cascade's solution first
UNSETTLED = 11  # a level the kernel's active-set step cannot settle: the QP backend decides
BAD_ROWS = 12  # run_program: a written row not finite, a bound NaN, unreachable or lower > upper
NON_FINITE = 13  # run_program solved the tick, but its q̈ or τ is not finite

# The columns of run_program's ``meta`` table, one row per cascade (compile-time constants of
# the kernel too, like the status codes); :func:`meta_row` fills one row by name.
META_FIRST_ROW = 0  # its first row in the program's row buffer
META_ROWS = 1  # its rows, all levels
META_FIRST_LEVEL = 2  # its first column of ``lv``
META_LEVELS = 3  # its levels
META_FIRST_REF = 4  # its first row of ``refx``
META_REFS = 5  # its offset cascades
META_FIRST_RMAP = 6  # its first row of ``rmap``
META_HARD_ROWS = 7  # the hard rows (the same for every cascade of a program)
META_HARD_START = 8  # the hard rows' first row in the row buffer
META_SLOT = 9  # its snapshot slot
META_START_SLOT = 10  # start from this slot's snapshot (-1: the hard rows; -2: the longest
#                       prefix solved in this call)
META_START_LEVEL = 11  # ... that snapshot's level
META_FIRST_TO_SOLVE = 12  # the first level to solve
META_WEIGHT_SLOT = 13  # the prm slot of its reference weight (-1: not a reference)
META_COLUMNS = 14


def meta_row(first_row: int, rows: int, first_level: int, levels: int, first_ref: int,
             refs: int, first_rmap: int, hard_rows: int, hard_start: int, slot: int,
             start_slot: int = -2, start_level: int = 0, first_to_solve: int = 0,
             weight_slot: int = -1) -> list[int]:
    """One row of ``meta`` (columns ``META_*``, in their order)."""
    return [first_row, rows, first_level, levels, first_ref, refs, first_rmap, hard_rows,
            hard_start, slot, start_slot, start_level, first_to_solve, weight_slot]


# The first slots of run_program's ``prm`` (compile-time constants of the kernel too); the β
# values and reference weights the rows and cascades index follow from PRM_HEADER on.
PRM_RANK_TOL = 0
PRM_FEAS_TOL = 1
PRM_RELAX_TOL = 2
PRM_DAMPING = 3  # λ_max² of the reference cascades' damping (0: exact references)
PRM_BAND = 4  # the damping's band ε / max(1, σ_max) (hqp_bench.qp.damping)
PRM_BLEND_DAMPING = 5  # Λ² of the cascades of weight 1 this tick (the blended one's; 0: exact)
PRM_HEADER = 6

# The trajectory kinds the compiled row assembly evaluates itself (``Trajectory.kernel_form``);
# a task hands any other kind's samples over in its reference buffer (``REF_GIVEN``).
REF_GIVEN = -1
REF_HOLD = 0
REF_QUINTIC = 1
REF_ELLIPSE = 2

# The drives' compiled write and checks (:mod:`hqp_bench.kernels.plant_tick`): their answers,
DRIVE_APPLIED = 0  # the command is applied
DRIVE_ENABLING = 1  # the first command: it enables the drives and is applied
DRIVE_REFUSED = 2  # not applied: a reflex tripped before
DRIVE_BAD_INPUT = 3  # not n finite values (or tables of another layout): nothing changed
DRIVE_TRIP = 4  # + k: check k trips now (the command refused from now on)
# the state they keep (``iw[DRIVE_I_STATE]``),
DRIVE_WAITING = 0  # switched on, waiting for the first command
DRIVE_ENABLED = 1  # operation enabled: every command checked
DRIVE_REFUSING = 2  # after a trip: every command refused
# the kinds of check, in hqp_bench.robots.limits.REFLEX_KINDS' order,
DRIVE_KIND_TORQUE_RATE = 0
DRIVE_KIND_VELOCITY = 1
DRIVE_KIND_ACCELERATION = 2
DRIVE_KIND_JERK = 3
# the rows of their float table ``fw`` (n columns, one per joint),
DRIVE_F_LO = 0  # the saturation: -torque
DRIVE_F_HI = 1  # +torque
DRIVE_F_PREV = 2  # the last command applied
DRIVE_F_ACC_PREV = 3  # the acceleration it was applied at
DRIVE_F_DIFF = 4  # the values the last check compared (|Δτ|, |q̇|, |q̈|, |Δq̈|)
DRIVE_F_BOUND = 5  # + k: check k's per-tick bound
# and the slots of their integer table ``iw``.
DRIVE_I_STATE = 0
DRIVE_I_TICKS = 1  # commands taken
DRIVE_I_CHECKS = 2  # how many checks
DRIVE_I_JOINT = 3  # the joint a trip names
DRIVE_I_KIND = 4  # + k: check k's kind (DRIVE_KIND_*)

__all__ += [name for name in list(globals()) if name.startswith("DRIVE_")]
