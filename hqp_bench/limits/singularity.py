"""Singularity avoidance (paper eqs. 20-22): split a task along its singular directions.

Householder QR with column pivoting of the task Jacobian, ``J P = Q R``, gives an orthonormal
``Q = [Q_ns Q_s]``: ``Q_ns`` spans the well-conditioned (non-singular) directions, ``Q_s`` the
ones that lose rank first. The task becomes ``Q_nsᵀ J`` (kept) and ``Q_sᵀ J`` (bounds likewise,
eq. 22), and the singular rows are removed continuously (eq. 11, β falling) as the
manipulability ``w = sqrt(det(J Jᵀ))`` falls from ``w_high`` to ``w_low``; they come back as it
rises again.

Choosing the singular directions *near* (not only at) a singularity: the number of singular
directions is fixed (``directions``, default 1: a 6-D task on a 7-DoF arm loses one direction at
a time at its boundary, elbow and wrist singularities). At the tick the split starts (β first
below 1) the column permutation P of the pivoted QR is frozen for the whole episode, and on
later ticks Q comes from the unpivoted QR of ``J P`` with each column's sign aligned with the
previous tick's. Pivoting anew every tick could swap pivot columns between ticks and make
``Q_s`` jump; with P frozen, Q varies continuously with J (its leading r columns stay well
conditioned), and at an exact singularity ``Q_s`` is exactly the left null space of J. A sign flip
of a row of ``Qᵀ J`` flips its bounds with it, so it would not change the constraint either.
"""

from __future__ import annotations

from typing import Annotated, ClassVar

import math

import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dgeqrf as _geqrf
from scipy.linalg.lapack import dorgqr as _orgqr
from scipy.linalg.lapack import dpotrf as _potrf
from pydantic import Field

from hqp_bench.spec_base import NonNeg, Positive, SpecProblem, unknown
from hqp_bench.limits.avoidance import AvoidanceContext, AvoidanceKindSpec, register_avoidance_kind


def manipulability(J: np.ndarray, kernel=None, work: np.ndarray | None = None) -> float:
    """Yoshikawa's index ``sqrt(det(J Jᵀ))`` (the paper's criterion), as the product of the
    diagonal of the Cholesky factor of ``J Jᵀ``; 0 where ``J Jᵀ`` is not positive definite
    (J has lost rank). ``kernel``: the compiled core's row assembly
    (``hqp_bench.kernels.rows``) to compute it with, instead of LAPACK through scipy, in
    ``work`` ((m, m) for an (m, n) J; a new array if None)."""
    if kernel is not None:
        m = J.shape[0]
        return kernel.manipulability(J, np.empty((m, m)) if work is None else work)
    c, info = _potrf(J @ J.T, lower=0, clean=0, overwrite_a=1)
    return math.prod(c.diagonal().tolist()) if info == 0 else 0.0


_NO_Q = np.zeros((0, 0))  # the compiled QR's previous Q at the start of an episode


def _complete_q(A: np.ndarray) -> np.ndarray:
    """The complete orthogonal factor Q (m, m) of ``A = Q R`` (LAPACK geqrf and orgqr, the
    routines of ``numpy.linalg.qr(A, mode="complete")``, without its wrapper)."""
    m, n = A.shape
    qr, tau, _, info = _geqrf(A)
    if info == 0:
        if n >= m:
            Q, _, info = _orgqr(qr[:, :m], tau)
        else:
            a = np.zeros((m, m), order="F")
            a[:, :n] = qr
            Q, _, info = _orgqr(a, tau)
        if info == 0:
            return Q
    return np.linalg.qr(A, mode="complete")[0]


def band_problem(w_low: float, w_high: float) -> str | None:
    """Why ``(w_low, w_high)`` is no manipulability band (eq. 21 needs w_high > w_low), or None."""
    return None if w_high > w_low else f"must be > w_low ({w_low:g}) (got {w_high:g})"


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


class SingularityAvoidance:
    """Per-tick split basis and activation of the singular rows of one task.

    β of the singular rows is the paper's ramp of w (smoothstep, 1 at ``w_high``, 0 at
    ``w_low``, Fig. 5b), optionally followed by a first-order low-pass (``filter_time`` s) and a
    rate limit (``rate_limit`` 1/s); both need the tick's time (``update(J, t)``) and are off by
    default. The abrupt variant removes the rows at once below the middle of the band and
    restores them above ``(1 + hysteresis)`` times it. Why the shipped scenario uses the plain
    ramp over a wide band, and what a lag on β does: docs/avoidance.md, "Singularity".
    """

    def __init__(self, task: str, w_low: float = 0.005, w_high: float = 0.02, directions: int = 1,
                 abrupt: bool = False, hysteresis: float = 0.1, filter_time: float = 0.0,
                 rate_limit: float = 0.0) -> None:
        if w_low < 0.0:
            raise ValueError(f"singularity ({task}): w_low must be >= 0, got {w_low}")
        if (why := band_problem(w_low, w_high)) is not None:
            raise ValueError(f"singularity ({task}): w_high {why}")
        if directions < 1:
            raise ValueError(f"singularity ({task}): directions must be >= 1")
        if hysteresis < 0.0 or filter_time < 0.0 or rate_limit < 0.0:
            raise ValueError(f"singularity ({task}): hysteresis, filter_time and rate_limit must be "
                             f">= 0, got {hysteresis}, {filter_time}, {rate_limit}")
        self.task = task
        self.w_low, self.w_high = float(w_low), float(w_high)
        self.directions = int(directions)
        self.abrupt = abrupt
        self.hysteresis = float(hysteresis)
        self.filter_time = float(filter_time)  # s, 0: no low-pass
        self.rate_limit = float(rate_limit)  # 1/s, 0: no rate limit
        self.perm: np.ndarray | None = None  # frozen pivot order during an episode
        self.Q: np.ndarray | None = None
        self.beta = 1.0
        self.target = 1.0  # β the ramp asks for (before the low-pass and the rate limit)
        self.w = np.nan
        self._t: float | None = None
        self._abrupt_removed = False
        self.kernel = None  # the compiled core's row assembly, set by use_compiled()
        self._work = np.empty((0, 0))  # the manipulability's J Jᵀ (update)
        self._qr_work = np.empty((0, 0))  # the compiled QR's scratch (update)

    def use_compiled(self, kernel) -> None:
        """The controller runs the compiled core: ``kernel`` (``hqp_bench.kernels.rows``)
        computes the manipulability and the split's basis Q."""
        self.kernel = kernel

    @property
    def active(self) -> bool:
        """True while the task is split (singular rows partially or fully removed)."""
        return self.beta < 1.0

    def _target(self, w: float) -> float:
        """β asked for by w (before the low-pass and the rate limit)."""
        if self.abrupt:
            # without transition: remove at once below the middle of the band, with hysteresis
            mid = 0.5 * (self.w_low + self.w_high)
            if w < mid:
                self._abrupt_removed = True
            elif w > mid * (1.0 + self.hysteresis):
                self._abrupt_removed = False
            return 0.0 if self._abrupt_removed else 1.0
        return _smooth((w - self.w_low) / (self.w_high - self.w_low))

    def _follow(self, target: float, t: float | None) -> float:
        """β moved towards ``target`` by the low-pass and the rate limit over the last tick."""
        dt = 0.0 if (t is None or self._t is None) else max(t - self._t, 0.0)
        self._t = t
        if self.abrupt or t is None or (self.filter_time == 0.0 and self.rate_limit == 0.0):
            return target
        if dt == 0.0:
            return self.beta
        step = target - self.beta
        if self.filter_time > 0.0:
            step *= -np.expm1(-dt / self.filter_time)
        if self.rate_limit > 0.0:
            step = min(max(step, -self.rate_limit * dt), self.rate_limit * dt)
        beta = self.beta + step
        return target if abs(target - beta) < 1e-6 else beta

    def update(self, J: np.ndarray, t: float | None = None) -> float:
        """Recompute w, β and (if splitting) the basis Q from the task Jacobian at time t;
        returns β."""
        m = J.shape[0]
        if self.directions >= m:
            raise ValueError(f"singularity ({self.task}): {self.directions} singular directions "
                             f"of a {m}-row task leave nothing")
        work = self._work
        if work.shape[0] != m:
            work = self._work = np.empty((m, m))
        self.w = manipulability(J, self.kernel, work)
        self.target = self._target(self.w)
        beta = self._follow(self.target, t)
        if beta >= 1.0:
            self.beta, self.perm, self.Q = 1.0, None, None
            return 1.0
        if self.perm is None:
            _, _, perm = scipy.linalg.qr(J, mode="economic", pivoting=True, check_finite=False)
            # int64 whatever scipy's build returns (int32 with LP64 LAPACK): the compiled QR's type
            self.perm = perm.astype(np.int64)
        if self.kernel is not None:  # the same QR and sign alignment, compiled: one call
            Q = np.empty((m, m))
            if self._qr_work.shape != (m, J.shape[1] + 1):
                self._qr_work = np.empty((m, J.shape[1] + 1))
            self.kernel.complete_q(J, self.perm, _NO_Q if self.Q is None else self.Q, Q,
                                   self._qr_work)
        else:
            Q = _complete_q(J[:, self.perm])
            if self.Q is not None:
                Q *= np.where(np.einsum("ij,ij->j", Q, self.Q) < 0.0, -1.0, 1.0)
        self.Q = Q
        self.beta = beta
        return beta

    @property
    def n_kept(self) -> int:
        assert self.Q is not None
        return self.Q.shape[0] - self.directions

    def split(self, J: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (21)-(22): rows ``Qᵀ J`` and bounds ``Qᵀ b`` (non-singular rows first)."""
        assert self.Q is not None
        return self.Q.T @ J, self.Q.T @ bound


@register_avoidance_kind
class SingularitySpec(AvoidanceKindSpec):
    """``avoidance.singularity``: eqs. (20)-(22) on one 6-D frame task."""

    key: ClassVar[str] = "singularity"
    slot: ClassVar[str] = "split"

    task: str | None = None
    w_low: NonNeg = 0.005
    w_high: Positive = 0.02
    directions: Annotated[int, Field(ge=1)] = 1
    hysteresis: NonNeg = 0.1  # abrupt variant: restored above (1 + hysteresis) x the band middle
    filter_time: NonNeg = 0.0  # s: first-order low-pass on β (0: none)
    rate_limit: NonNeg = 0.0  # 1/s: largest |dβ/dt| (0: none)

    def check(self, ctx: AvoidanceContext) -> None:
        if (why := band_problem(self.w_low, self.w_high)) is not None:
            raise SpecProblem(("w_high",), why)
        if self.task is None:
            if self.enabled:
                raise SpecProblem(("task",), "required key is missing (the 6-D frame task to protect)")
            return
        known = [t.name for t in ctx.tasks]
        if self.task not in known:
            raise SpecProblem(("task",), unknown("task", self.task, known).replace("the model has", "tasks"))
        t = next(t for t in ctx.tasks if t.name == self.task)
        if t.type != "frame" or t.position_only:
            what = "a position_only (3-D) frame task" if t.type == "frame" else f"a {t.type} task"
            raise SpecProblem(("task",), f"must be a 6-D frame task (an equality task); "
                              f"{self.task!r} is {what}")
        if self.directions >= 6:
            raise SpecProblem(("directions",), f"must be < 6 (the task's rows) (got {self.directions})")

    def make(self, ctx: AvoidanceContext) -> list[SingularityAvoidance]:
        if not self.enabled:
            return []
        return [SingularityAvoidance(self.task, w_low=self.w_low, w_high=self.w_high,
                                     directions=self.directions, abrupt=ctx.abrupt,
                                     hysteresis=self.hysteresis, filter_time=self.filter_time,
                                     rate_limit=self.rate_limit)]
