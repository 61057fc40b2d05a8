"""The problem types of the strict hierarchy (Kim et al. eqs. 5 and 8): a :class:`Level` of rows
``lower <= A x <= upper``, the :class:`HQPProblem` every core solves (levels, hard rows,
damping), the status of a solve and its :class:`HQPSolution`.

Numpy only: a recording, a scenario schema or a comparison can name a status or build a level
without importing a solver (:mod:`hqp_bench.qp.hqp` re-exports all of these).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from functools import lru_cache

import numpy as np


class HQPStatus(IntEnum):
    """Outcome of :meth:`HierarchicalQP.solve`; anything but SOLVED is a failure."""

    SOLVED = 0
    MAX_ITER = 1  # a level's QP hit its iteration bound (cold re-solve included)
    INFEASIBLE = 2  # the hard rows (or inherited constraints) admit no point
    NUMERICAL = 3  # the backend returned a non-finite or otherwise unusable point


@lru_cache(maxsize=64)
def _inequality_kinds(m: int) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """Row kinds of ``m`` proper inequality rows (read-only masks, shared)."""
    is_eq, is_in = np.zeros(m, dtype=bool), np.ones(m, dtype=bool)
    is_eq.flags.writeable = is_in.flags.writeable = False
    return is_eq, is_in, False, m > 0


@dataclass(frozen=True)
class Level:
    """One priority level: rows ``lower <= A x <= upper`` (eq. 8, one line of the constraints)."""

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        A, lo, hi = self.A, self.lower, self.upper
        if not (type(A) is np.ndarray and A.dtype == np.float64 and A.ndim == 2):
            A = np.atleast_2d(np.asarray(A, dtype=float))
        if not (type(lo) is np.ndarray and lo.dtype == np.float64 and lo.ndim == 1):
            lo = np.atleast_1d(np.asarray(lo, dtype=float)).ravel()
        if not (type(hi) is np.ndarray and hi.dtype == np.float64 and hi.ndim == 1):
            hi = np.atleast_1d(np.asarray(hi, dtype=float)).ravel()
        m = A.shape[0]
        # (lo <= hi everywhere: no NaN, so lo < inf everywhere iff its largest is, and hi >
        # -inf iff its smallest is; a reduction and a scalar test cost 1.5 µs, a comparison of
        # every row and all() 2.2; math.isfinite on the sum 0.8 less than np.isfinite)
        if A.ndim != 2 or lo.shape != (m,) or hi.shape != (m,) or not (
                math.isfinite(A.sum()) and (lo <= hi).all()
                and (m == 0 or (lo.max() < np.inf and hi.min() > -np.inf))):
            self._explain(A, lo, hi)  # raises with the reason
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def _explain(self, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        label = f"level {self.name!r}" if self.name else "level"
        if A.ndim != 2:
            raise ValueError(f"{label}: A must be 2-D, got shape {A.shape}")
        m = A.shape[0]
        if lo.shape != (m,) or hi.shape != (m,):
            raise ValueError(
                f"{label}: A has {m} rows but lower/upper have shapes {lo.shape}/{hi.shape}")
        if not np.isfinite(A).all():
            bad = np.argwhere(~np.isfinite(A))[0]
            raise ValueError(f"{label}: A[{bad[0]}, {bad[1]}] is {A[tuple(bad)]} (not finite)")
        if np.isnan(lo).any() or np.isnan(hi).any():
            row = int(np.flatnonzero(np.isnan(lo) | np.isnan(hi))[0])
            raise ValueError(f"{label}: bound of row {row} is NaN")
        if (lo > hi).any():
            row = int(np.flatnonzero(lo > hi)[0])
            raise ValueError(f"{label}: row {row} has lower {lo[row]} > upper {hi[row]}")
        bad = np.flatnonzero((lo == np.inf) | (hi == -np.inf))
        if bad.size:
            row = int(bad[0])
            raise ValueError(f"{label}: row {row} has an unreachable bound ({lo[row]}, {hi[row]})")
        raise ValueError(f"{label}: values too large to be summed (overflow)")

    @classmethod
    def trusted(cls, A: np.ndarray, lower: np.ndarray, upper: np.ndarray, name: str = "",
                inequalities: bool = False) -> "Level":
        """A level from arrays already known to be valid (float64, right shapes, finite A,
        lower <= upper): no checks, for levels the library builds itself every tick.

        ``inequalities=True`` states that every row is a proper inequality (``lower < upper``,
        a finite side), e.g. torque limits: the row kinds are then known without comparing.
        """
        lvl = object.__new__(cls)
        d = lvl.__dict__
        d["A"], d["lower"], d["upper"], d["name"] = A, lower, upper, name
        if inequalities:
            d["_kinds"] = _inequality_kinds(A.shape[0])
        return lvl

    @classmethod
    def equality(cls, A: np.ndarray, b: np.ndarray, name: str = "") -> "Level":
        """The equality rows ``A x = b``, validated with one check on the fast path.

        ``lower`` and ``upper`` are the same array and the row kinds are known without
        comparing them: the cheap constructor for the equality tasks built every tick.
        """
        if not (type(A) is np.ndarray and A.dtype == np.float64 and A.ndim == 2
                and type(b) is np.ndarray and b.dtype == np.float64 and b.shape == (A.shape[0],)
                and math.isfinite(A.sum() + b.sum())):
            return cls(A, b, b, name)  # the checked constructor: converts or explains
        return cls.trusted_equality(A, b, name)

    @classmethod
    def trusted_equality(cls, A: np.ndarray, b: np.ndarray, name: str = "") -> "Level":
        """:meth:`equality` without the check, for rows the library builds itself (blended)."""
        return cls.trusted(A, b, b, name)

    @property
    def m(self) -> int:
        """Number of rows."""
        return self.A.shape[0]

    @property
    def row_kinds(self) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        """(equality mask, inequality mask, all rows equalities, any inequality), cached: a
        level is pushed into several cascades per tick."""
        kinds = self.__dict__.get("_kinds")
        if kinds is None:
            lo, hi = self.lower, self.upper
            is_eq = lo == hi
            is_in = ~is_eq & (np.isfinite(lo) | np.isfinite(hi))
            kinds = (is_eq, is_in, bool(is_eq.all()), bool(is_in.any()))
            object.__setattr__(self, "_kinds", kinds)
        return kinds

    def slack(self, x: np.ndarray) -> np.ndarray:
        """The smallest ``w`` with ``lower <= A x + w <= upper``."""
        ax = self.A @ x
        return np.minimum(np.maximum(ax, self.lower), self.upper) - ax


class HQPProblem:
    """One cascade, the one type every core consumes (:class:`~hqp_bench.qp.cores.Core`; as
    TSID's ``HQPData`` is the only type its solvers see): the ``levels`` (highest priority
    first), the ``hard`` rows that hold in every level's QP (None: none), and the damping of
    its equality levels near a rank loss (``damping`` = ``Λ²``, ``band``; 0: the exact
    cascade, :mod:`hqp_bench.qp.damping`). A value: its levels are not copied, not changed."""

    __slots__ = ("levels", "hard", "damping", "band")

    def __init__(self, levels, hard: Level | None = None, damping: float = 0.0,
                 band: float = 0.0) -> None:
        self.levels: tuple[Level, ...] = tuple(levels)
        self.hard = hard
        self.damping = float(damping)
        self.band = float(band)

    def check_columns(self, n: int) -> None:
        """Every level (and the hard rows) has ``n`` columns, else the reference's
        ``ValueError`` naming the level."""
        hard = self.hard
        if hard is not None and hard.A.shape[1] != n:
            raise ValueError(f"hard level: A has {hard.A.shape[1]} columns, solver expects {n}")
        for lvl in self.levels:
            if lvl.A.shape[1] != n:
                raise ValueError(
                    f"level {lvl.name!r}: A has {lvl.A.shape[1]} columns, solver expects {n}")


@dataclass
class HQPSolution:
    """Result of one cascade."""

    x: np.ndarray
    slacks: list[np.ndarray]
    n_qp: int
    status: HQPStatus
    failed_level: int | None = None
    message: str = ""
    n_backend_qp: int = 0  # how many of the n_qp level solves needed the QP backend
    freedom: list[int] = field(default_factory=list)  # null-space dimension entering each level
    withheld: float = 0.0  # the largest share of a least-squares step the damping withheld

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED


__all__ = ["HQPStatus", "HQPProblem", "HQPSolution", "Level"]
