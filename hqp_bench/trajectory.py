"""Reference trajectories: position, velocity and acceleration at time t; and their registry.

All trajectories are offsets from an origin fixed when the task starts (the measured pose or
configuration at that instant), so a scenario says "move -20 cm in y" rather than where the
arm happens to be. Every profile starts and ends at rest with zero acceleration (C² in time),
so the feed-forward terms of the PD tasks never jump.

A trajectory kind is a :class:`Trajectory` plus its spec, a :class:`TrajectorySpecBase`
subclass with a ``type: Literal["<name>"]`` field, ``check`` (the task-dependent checks) and
``make`` (the runtime trajectory), registered with :func:`register_trajectory_kind`. Every
task's ``trajectory:`` key (the tagged union :func:`trajectory_spec_union`), its validation,
:mod:`hqp_bench.scenario.build` and the docs' list read :data:`TRAJECTORY_KINDS`; an unknown ``type``
lists the registered ones. ``docs/architecture.md`` shows how to add one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from hqp_bench.kernels.codes import REF_ELLIPSE, REF_GIVEN, REF_HOLD, REF_QUINTIC
from hqp_bench.kernels.time_laws import ellipse_phase, quintic_scaling
from hqp_bench.registry import Registry
from hqp_bench.spec_base import (NonNeg, Positive, SpecModel, SpecProblem, register_tagged,
                                 tagged_union)

__all__ = ["Trajectory", "Hold", "Quintic", "Ellipse", "quintic_scaling", "ellipse_phase",
           "TrajectorySpecBase",
           "HoldSpec", "QuinticSpec", "EllipseSpec", "TRAJECTORY_KINDS",
           "register_trajectory_kind", "trajectory_kind_names", "trajectory_spec_union"]


class Trajectory:
    """An offset trajectory of dimension ``dim``: ``sample(t) -> (offset, velocity, acceleration)``."""

    dim: int

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """:meth:`sample` written into ``out`` (3, dim): offset, velocity, acceleration rows.

        The tasks' per-tick path calls this for a kind without a :meth:`kernel_form`; a kind
        may override it to write without allocating (the default copies :meth:`sample`'s
        arrays)."""
        out[0], out[1], out[2] = self.sample(t)

    def kernel_form(self) -> tuple[int, float, float, np.ndarray] | None:
        """The trajectory as the compiled row assembly evaluates it itself, ``(kind, p0, p1,
        vector)`` (kinds: ``hqp_bench.kernels.codes.REF_*``), or None (see :meth:`kernel_input`).
        A built-in kind gives None for a subclass that overrides :meth:`sample`."""
        return None

    def kernel_input(self, t: float, out: np.ndarray) -> tuple[int, float, float, np.ndarray]:
        """What a task hands the compiled row assembly: :meth:`kernel_form`, or for a kind
        without one its samples at t, written into the task's buffer ``out`` (3, dim) by
        :meth:`sample_into`, and ``REF_GIVEN``."""
        form = self.kernel_form()
        if form is None:
            self.sample_into(t, out)
            return _GIVEN
        return form


# ---------------------------------------------------------------- the registry
class TrajectorySpecBase(SpecModel):
    """The YAML spec of one trajectory kind. Subclasses add ``type: Literal["<name>", ...]`` and
    their keys, and implement :meth:`check` and :meth:`make`."""

    def check(self, dim: int, angular: bool, task: str, task_type: str) -> None:
        """The checks that need the task: ``dim`` values per offset, ``angular`` (rad, degrees
        allowed) or not (m). Raise :class:`SpecProblem` with the path relative to the spec."""
        raise NotImplementedError

    def make(self, dim: int) -> Trajectory:
        """The runtime trajectory of dimension ``dim`` (the spec already checked)."""
        raise NotImplementedError


#: the registered trajectory kinds by their YAML ``type`` name (aliases included), in order
#: (sealed once the schema's union is assembled: later kinds could not join it)
TRAJECTORY_KINDS: Registry[type[TrajectorySpecBase]] = Registry("trajectory kind")


def register_trajectory_kind(spec: type[TrajectorySpecBase]) -> type[TrajectorySpecBase]:
    """Class decorator: make ``spec`` a trajectory kind of the scenario files.

    Kinds register when their module is imported, before the scenario schema is assembled
    (importing :mod:`hqp_bench.tasks` assembles it); registering later raises, as the kind could
    not be validated."""
    if not (isinstance(spec, type) and issubclass(spec, TrajectorySpecBase)):
        raise TypeError(f"{spec!r} is not a TrajectorySpecBase subclass")
    return register_tagged(TRAJECTORY_KINDS, spec)


def trajectory_kind_names() -> tuple[str, ...]:
    """Every registered ``type`` name, aliases included."""
    return tuple(TRAJECTORY_KINDS)


def trajectory_spec_union() -> Any:
    """The tagged union of every registered trajectory spec (the schema of a ``trajectory`` key)."""
    TRAJECTORY_KINDS.seal("the scenario schema was assembled: import its module before "
                          "hqp_bench.tasks / hqp_bench.scenario")
    return tagged_union(TRAJECTORY_KINDS)


# ---------------------------------------------------------------- the kinds
_NO_VECTOR = np.zeros(0)  # the vector of a kernel form that needs none
_GIVEN = (REF_GIVEN, 0.0, 0.0, _NO_VECTOR)  # samples in the task's buffer
_HOLD = (REF_HOLD, 0.0, 0.0, _NO_VECTOR)  # a hold's kernel form


@dataclass
class Hold(Trajectory):
    """Stay at the origin."""

    dim: int

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(self.dim)
        return z, z.copy(), z.copy()

    def kernel_form(self) -> tuple[int, float, float, np.ndarray] | None:
        return _HOLD if type(self).sample is Hold.sample else None


@register_trajectory_kind
class HoldSpec(TrajectorySpecBase):
    """Stay at the start pose / configuration."""

    type: Literal["hold"]

    def check(self, dim: int, angular: bool, task: str, task_type: str) -> None:
        """Nothing to check: a hold has no values."""

    def make(self, dim: int) -> Trajectory:
        return Hold(dim)


@dataclass
class Quintic(Trajectory):
    """Straight line from the origin to ``offset`` with a minimum-jerk profile over [t0, t0+duration]."""

    offset: np.ndarray
    t0: float
    duration: float

    def __post_init__(self) -> None:
        self.offset = np.asarray(self.offset, dtype=float)
        self.dim = self.offset.size

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = quintic_scaling(t, self.t0, self.duration)
        return self.offset * s, self.offset * sd, self.offset * sdd

    def kernel_form(self) -> tuple[int, float, float, np.ndarray] | None:
        if type(self).sample is not Quintic.sample:
            return None
        return REF_QUINTIC, float(self.t0), float(self.duration), self.offset


@register_trajectory_kind
class QuinticSpec(TrajectorySpecBase):
    """Minimum-jerk straight line from the start to ``offset`` over [start, start + duration]."""

    type: Literal["quintic", "line"]
    offset: list[float] | None = None  # m (position offsets) or rad (joint / orientation tasks)
    offset_deg: list[float] | None = None  # degrees, angular offsets only
    start: NonNeg = 0.0
    duration: Positive

    def check(self, dim: int, angular: bool, task: str, task_type: str) -> None:
        """Exactly one of offset / offset_deg (degrees only for angular offsets), ``dim`` values."""
        unit = "rad" if angular else "m"
        if self.offset is not None and self.offset_deg is not None:
            raise SpecProblem(("offset_deg",), "give offset or offset_deg, not both")
        if self.offset_deg is not None and not angular:
            raise SpecProblem(("offset_deg",), "offset_deg is for angular offsets (joint and "
                              f"orientation tasks); a {task_type} task's offset is in metres "
                              "(use offset)")
        if self.offset is None and self.offset_deg is None:
            raise SpecProblem(("offset",), f"required key is missing "
                              f"({dim} values, {unit}{' (or offset_deg)' if angular else ''})")
        key = "offset" if self.offset is not None else "offset_deg"
        off = getattr(self, key)
        if len(off) != dim:
            raise SpecProblem((key,), f"needs {dim} value(s) for task {task!r} (got {len(off)})")

    def make(self, dim: int) -> Trajectory:
        off = (np.radians(self.offset_deg) if self.offset_deg is not None
               else np.asarray(self.offset, float))
        return Quintic(off, self.start, self.duration)


@dataclass(frozen=True)
class Ellipse(Trajectory):
    """An ellipse through the origin in the plane spanned by unit vectors ``u`` and ``v``.

    offset(θ) = a (cos θ - 1) u + b sin θ v, so θ = 0 is the start point. The phase θ(t)
    accelerates smoothly (minimum-jerk) from rest to ``2π/period`` over ``ramp`` seconds, so
    the reference starts at rest (:func:`ellipse_phase`). Immutable (``u``, ``v`` read-only),
    so that its kernel form is made once.
    """

    a: float
    b: float
    u: np.ndarray
    v: np.ndarray
    period: float
    t0: float = 0.0
    ramp: float = 1.0

    def __post_init__(self) -> None:
        u = np.array(self.u, dtype=float)
        v = np.array(self.v, dtype=float)
        u.flags.writeable = v.flags.writeable = False
        set_ = object.__setattr__
        set_(self, "u", u)
        set_(self, "v", v)
        set_(self, "dim", u.size)
        # the kernel form's vector: a, b, period, u, v (private and left writable: numba types
        # a read-only array apart, and would compile the task kernels again at the first tick)
        set_(self, "_packed", np.concatenate(([self.a, self.b, self.period], u, v)).astype(float))

    def _phase(self, t: float) -> tuple[float, float, float]:
        tau = t - self.t0
        s, sd, _ = quintic_scaling(tau, 0.0, self.ramp)
        return ellipse_phase(tau, self.ramp, self.period, s, sd)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th, thd, thdd = self._phase(t)
        c, s = math.cos(th), math.sin(th)  # the C library's, as in the compiled row assembly
        p = self.a * (c - 1.0) * self.u + self.b * s * self.v
        dp = -self.a * s * self.u + self.b * c * self.v  # d p / d θ
        ddp = -self.a * c * self.u - self.b * s * self.v
        return p, dp * thd, ddp * thd * thd + dp * thdd

    def kernel_form(self) -> tuple[int, float, float, np.ndarray] | None:
        cls = type(self)
        if cls.sample is not Ellipse.sample or cls._phase is not Ellipse._phase:
            return None
        return REF_ELLIPSE, float(self.t0), float(self.ramp), self._packed


@register_trajectory_kind
class EllipseSpec(TrajectorySpecBase):
    """offset(θ) = a (cos θ - 1) u + b sin θ v, θ ramping up to 2π/period over ``ramp`` s."""

    type: Literal["ellipse"]
    a: NonNeg
    b: NonNeg
    u: list[float] = [1.0, 0.0, 0.0]
    v: list[float] = [0.0, 1.0, 0.0]
    period: Positive
    start: NonNeg = 0.0
    ramp: NonNeg = 1.0

    def check(self, dim: int, angular: bool, task: str, task_type: str) -> None:
        """``u`` and ``v``: ``dim`` values each, non-zero, not parallel."""
        for key in ("u", "v"):
            vec = getattr(self, key)
            if len(vec) != dim:
                raise SpecProblem((key,), f"needs {dim} value(s) for task {task!r} (got {len(vec)})")
            if np.linalg.norm(vec) < 1e-9:
                raise SpecProblem((key,), "must not be the zero vector")
        u = np.asarray(self.u) / np.linalg.norm(self.u)
        v = np.asarray(self.v) / np.linalg.norm(self.v)
        if abs(float(u @ v)) > 0.999:
            raise SpecProblem(("v",), "must not be parallel to u (the ellipse's plane)")

    def make(self, dim: int) -> Trajectory:
        u = np.asarray(self.u, float)
        v = np.asarray(self.v, float)
        return Ellipse(self.a, self.b, u / np.linalg.norm(u), v / np.linalg.norm(v), self.period,
                       self.start, self.ramp)
