"""Joint-limit avoidance (paper eq. 19), both limits of every joint.

Per joint i one bilateral row on q̈_i (J = e_iᵀ):

    lower = kp((q_min + α) - q) - kv q̇   inside the lower buffer (q < q_min + α), else -a_default
    upper = kp((q_max - α) - q) - kv q̇   inside the upper buffer (q > q_max - α), else +a_default

of which only the side of the nearer limit is kept (the other is unbounded, see ``rows``).

Its activation rises from 0 at the buffer edge to 1 at the soft limit (smoothstep of the depth,
Fig. 5a); the controller blends the row in with eq. 11 (``continuous``) or, with ``abrupt``,
inserts it with β = 1 as soon as the joint enters the buffer (the paper's "without transition").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, ClassVar

import numpy as np

from hqp_bench.model.robot import RobotModel
from hqp_bench.spec_base import DampingGain, NonNeg, Positive, Stiffness, SpecProblem, unknown, vector
from hqp_bench.limits.avoidance import (AvoidanceContext, AvoidanceKindSpec, AvoidanceRow,
                                       AvoidanceSource, Hysteresis, activation_ramp,
                                       register_avoidance_kind)


def buffer_problem(q_min: np.ndarray, q_max: np.ndarray, buffer: float,
                   joint_names: Sequence[str] | None = None) -> str | None:
    """Why the activation ``buffer`` (rad) does not fit the soft ranges (eq. 19 needs
    2 buffer < q_max - q_min on every joint, so the two buffers never overlap), or None."""
    narrow = np.flatnonzero(2 * buffer >= np.asarray(q_max) - np.asarray(q_min))
    if not narrow.size:
        return None
    j = int(narrow[0])
    name = joint_names[j] if joint_names is not None else f"joint index {j}"
    return (f"must be less than half of every joint's soft range "
            f"({name}: {math.degrees(q_max[j] - q_min[j]):.1f}°)")


class JointLimitAvoidance(AvoidanceSource):
    """Eq. (19) rows for the joints nearest their (soft) limits."""

    name = "joint_limits"

    def __init__(self, q_min: Sequence[float], q_max: Sequence[float], buffer: float = np.radians(5),
                 kp: float = 400.0, kv: float = 20.0, default_accel: float = 2000.0,
                 hysteresis: float = 0.1, abrupt: bool = False,
                 joint_names: Sequence[str] | None = None) -> None:
        # copies, read-only: depth() works from edges made of them once
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self.q_min.flags.writeable = self.q_max.flags.writeable = False
        if self.q_min.shape != self.q_max.shape or np.any(self.q_min >= self.q_max):
            raise ValueError("joint limits: every soft lower limit must be below its upper limit")
        if buffer <= 0:
            raise ValueError(f"joint limits: buffer {buffer} rad must be positive")
        if (why := buffer_problem(self.q_min, self.q_max, buffer, joint_names)) is not None:
            raise ValueError(f"joint limits: buffer {buffer} rad {why}")
        self.n = self.q_min.size
        self.buffer = float(buffer)
        self.kp, self.kv = float(kp), float(kv)
        self.default_accel = float(default_accel)
        self.abrupt = abrupt
        self.joint_names = list(joint_names) if joint_names else [f"joint{i + 1}" for i in range(self.n)]
        if len(self.joint_names) != self.n:
            raise ValueError(f"joint limits: {len(self.joint_names)} joint names for {self.n} "
                             "joints")
        self._hyst = Hysteresis(hysteresis)
        self._eye = np.eye(self.n)
        self._keys = [f"joint_limit:{name}" for name in self.joint_names]
        # the buffers' inner edges, for depth() and the rows (the compiled core's as arrays)
        edges = (self.q_min + self.buffer, self.q_max - self.buffer)
        self._edges = (edges[0].tolist(), edges[1].tolist())
        self._edge_arrays = edges
        self._depths = np.zeros(self.n)
        self.kernel = None  # the compiled row assembly (use_compiled)

    def use_compiled(self, kernel) -> None:
        self.kernel = kernel

    def depth(self, q: np.ndarray) -> list[float]:
        """How far each joint is into its nearer buffer, in buffers (0 edge, 1 soft limit).

        In Python floats, a list: for the arm's few joints seven numpy operations cost about
        10 µs a tick in the loop (cold caches), this loop a fraction of it; the same IEEE
        operations in the same order."""
        b = self.buffer
        return [max((lo - x) / b, (x - hi) / b) for x, lo, hi in zip(q.tolist(), *self._edges)]

    def rows(self, robot: RobotModel, t: float) -> list[AvoidanceRow]:
        q, qd = robot.q, robot.qd
        if self.kernel is not None:  # depth(), compiled (the same floats), and its largest
            deepest = self.kernel.joint_depths(q, *self._edge_arrays, self.buffer, self._depths)
            if not self._hyst.present and deepest <= 0.0:
                return []  # no joint in its buffer, none held by the hysteresis
            u = self._depths.tolist()
        else:
            u = self.depth(q)
            if not self._hyst.present and (not u or max(u) <= 0.0):
                return []
        out = []
        lo_edge, hi_edge = self._edges
        for i, key in enumerate(self._keys):
            if not self._hyst.update(key, u[i]):
                continue
            # The side away from the limit is unbounded (the paper's default ±a bound there would
            # make the blended row an equality at β = 0, eq. 11); ``default_accel`` bounds the
            # limit side while the joint sits in the hysteresis band outside the buffer.
            lower, upper = -np.inf, np.inf
            near_low = q[i] - self.q_min[i] < self.q_max[i] - q[i]
            if near_low:
                lower = (self.kp * (lo_edge[i] - q[i]) - self.kv * qd[i]
                         if q[i] < lo_edge[i] else -self.default_accel)
            else:
                upper = (self.kp * (hi_edge[i] - q[i]) - self.kv * qd[i]
                         if q[i] > hi_edge[i] else self.default_accel)
            beta = 1.0 if self.abrupt else activation_ramp(u[i])
            out.append(AvoidanceRow(key, self._eye[i], 0.0, lower, upper, beta))
        return out


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}°"


@register_avoidance_kind
class JointLimitsSpec(AvoidanceKindSpec):
    """``avoidance.joint_limits``: eq. (19) on every joint; soft limits default to the model's
    ranges."""

    key: ClassVar[str] = "joint_limits"

    buffer_deg: Positive = 5.0
    kp: Stiffness = 400.0
    kv: DampingGain = 20.0
    default_accel: Positive = 2000.0
    hysteresis: NonNeg = 0.1
    soft_limits_deg: dict[str, Annotated[list[float], vector(2)]] = {}

    def soft_limits(self, ctx: AvoidanceContext) -> tuple[np.ndarray, np.ndarray]:
        """(q_min, q_max), rad: the model's ranges narrowed by ``soft_limits_deg``."""
        lo, hi = ctx.q_range
        for name, (a, b) in self.soft_limits_deg.items():
            j = ctx.facts.joint_index[name]
            lo[j], hi[j] = math.radians(a), math.radians(b)
        return lo, hi

    def check(self, ctx: AvoidanceContext) -> None:
        q_lo, q_hi = ctx.q_range
        limited = ctx.limited
        names = ctx.facts.joint_names
        lo, hi = q_lo.copy(), q_hi.copy()
        for name, (a, b) in self.soft_limits_deg.items():
            p = ("soft_limits_deg", name)
            if name not in ctx.facts.joint_index:
                raise SpecProblem(p, unknown("joint", name, names))
            j = ctx.facts.joint_index[name]
            ra, rb = math.radians(a), math.radians(b)
            if not ra < rb:
                raise SpecProblem(p, f"the lower limit must be below the upper (got [{a:g}, {b:g}])")
            if limited[j] and (ra < q_lo[j] - 1e-9 or rb > q_hi[j] + 1e-9):
                raise SpecProblem(p, f"soft limits can only narrow the model's range "
                                  f"[{_deg(q_lo[j])}, {_deg(q_hi[j])}] (got [{a:g}, {b:g}])")
            lo[j], hi[j] = ra, rb
        if (why := buffer_problem(lo, hi, math.radians(self.buffer_deg), names)) is not None:
            raise SpecProblem(("buffer_deg",), why)

    def make(self, ctx: AvoidanceContext) -> list[JointLimitAvoidance]:
        if not self.enabled:
            return []
        q_min, q_max = self.soft_limits(ctx)
        return [JointLimitAvoidance(
            q_min, q_max, buffer=math.radians(self.buffer_deg), kp=self.kp, kv=self.kv,
            default_accel=self.default_accel, hysteresis=self.hysteresis, abrupt=ctx.abrupt,
            joint_names=ctx.robot.joint_names)]
