"""The building blocks of the scenario schema that extension modules share.

:mod:`hqp_bench.scenario` assembles the whole schema; a task type's spec (in its own module,
registered in :mod:`hqp_bench.tasks.registry`) builds on the pieces here: :class:`SpecModel`
(strict, ``extra="forbid"``), the value types (:data:`Gain`, :data:`Name`, ...), the trajectory
specs, and :class:`SpecProblem`, the model-dependent problem a spec reports relative to itself
(the scenario turns it into ``file:line: key: reason``). No MuJoCo here.
"""

from __future__ import annotations

import difflib
import math
import typing
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field
from pydantic_core import PydanticCustomError

from hqp_bench.trajectory import Ellipse, Hold, Quintic, Trajectory


class SpecProblem(Exception):
    """A problem of one spec: ``path`` relative to the spec (``("site",)``), one-line ``reason``."""

    def __init__(self, path: tuple, reason: str) -> None:
        self.path = tuple(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def show(value: Any, limit: int = 40) -> str:
    """A short YAML-like rendering of an offending value for a message."""
    if value is None:
        s = "null"
    elif isinstance(value, bool):
        s = "true" if value else "false"
    elif isinstance(value, str):
        s = repr(value)
    elif isinstance(value, float):
        s = "nan" if math.isnan(value) else (".inf" if value == math.inf else
                                               "-.inf" if value == -math.inf else f"{value:g}")
    elif isinstance(value, int):
        s = str(value)
        if len(s) > 20:
            s = f"{s[:8]}...({len(s)} digits)"
    elif isinstance(value, dict):
        s = "a mapping"
    elif isinstance(value, list):
        s = "[" + ", ".join(show(v, limit) for v in value[:8]) + (", ...]" if len(value) > 8 else "]")
    else:
        s = repr(value)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def listing(names: typing.Iterable[str], limit: int = 12) -> str:
    names = [n for n in names if n]
    s = ", ".join(names[:limit])
    return s + (", ..." if len(names) > limit else "") if names else "(none)"


def unknown(kind: str, name: Any, known: typing.Sequence[str]) -> str:
    close = difflib.get_close_matches(str(name), list(known), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown {kind} {show(name)}{hint} (the model has: {listing(known)})"


def vector(n: int):
    """A validator: the list has exactly ``n`` values."""
    def check(v: list[float]) -> list[float]:
        if len(v) != n:
            raise PydanticCustomError("vector_length", "must have exactly {n} values (got {m})",
                                      {"n": n, "m": len(v)})
        return v
    return AfterValidator(check)


def _gain(v: Any) -> float | list[float]:
    """A gain: a number or a list of numbers, finite and >= 0 (its length is checked later)."""
    items = v if isinstance(v, list) else [v]
    if isinstance(v, list) and not v:
        raise PydanticCustomError("gain", "must be a number or a non-empty list of numbers")
    for i, x in enumerate(items):
        where = f"[{i}] " if isinstance(v, list) else ""
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise PydanticCustomError("gain", "{w}must be a number (got {got})",
                                      {"w": where, "got": show(x)})
        try:
            xf = float(x)
        except OverflowError:
            xf = math.inf
        if not math.isfinite(xf):
            raise PydanticCustomError("gain", "{w}must be a finite number (got {got})",
                                      {"w": where, "got": show(x)})
        if xf < 0:
            raise PydanticCustomError("gain", "{w}must be >= 0 (got {got})",
                                      {"w": where, "got": show(x)})
    return [float(x) for x in v] if isinstance(v, list) else float(v)


Gain = Annotated[Any, AfterValidator(_gain)]
NonNeg = Annotated[float, Field(ge=0)]
Positive = Annotated[float, Field(gt=0)]
Vec3 = Annotated[list[float], vector(3)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]


class SpecModel(BaseModel):
    """Every spec: unknown keys are errors, types are strict, numbers finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_default=False)


# ---------------------------------------------------------------- trajectories
class HoldSpec(SpecModel):
    """Stay at the start pose / configuration."""

    type: Literal["hold"]

    def check(self, dim: int, angular: bool, task: str, task_type: str) -> None:
        """Nothing to check: a hold has no values."""

    def make(self, dim: int) -> Trajectory:
        return Hold(dim)


class QuinticSpec(SpecModel):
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


class EllipseSpec(SpecModel):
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


TrajectorySpec = Annotated[Union[HoldSpec, QuinticSpec, EllipseSpec], Field(discriminator="type")]
