"""The building blocks of the scenario schema that extension modules share.

:mod:`hqp_bench.scenario.schema` assembles the whole schema; a task type's spec (in its own module,
registered in :mod:`hqp_bench.tasks.registry`), a trajectory kind's spec (registered in
:mod:`hqp_bench.trajectory`) and an avoidance kind's (:mod:`hqp_bench.limits.avoidance`) build
on the pieces here: :class:`SpecModel` (strict, ``extra="forbid"``), the value types
(:data:`Gain`, :data:`Name`, ...), :class:`SpecProblem`, the model-dependent problem a spec
reports relative to itself (the scenario turns it into ``file:line: key: reason``), the tagged
unions of a :class:`~hqp_bench.registry.Registry` of specs, and the task name no task may take
(:data:`AVOIDANCE_LEVEL`). A leaf module below every layer that uses it: no MuJoCo here, and
nothing of the package but :mod:`hqp_bench.registry`.
"""

from __future__ import annotations

import difflib
import math
import typing
from collections.abc import Mapping
from typing import Annotated, Any, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field
from pydantic_core import PydanticCustomError

from hqp_bench.registry import Registry

#: the name of the controller's state-driven avoidance level, at the top of every cascade: no
#: task may take it (the task name's check and the stack edits read it here)
AVOIDANCE_LEVEL = "avoidance"


def reserved_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a task (it is the avoidance level's), or None."""
    if name == AVOIDANCE_LEVEL:
        return f"the task name {name!r} is reserved (the controller's avoidance level)"
    return None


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


#: The stiffest gains that can run (issue 33). A task's kp (1/s²) and kd (1/s) set the
#: commanded acceleration; at the plant's 0.5 ms tick kp·dt² = 0.25 and kd·dt = 1 are the limits
#: a sampled loop can still follow (kd = 2 sqrt(kp), critical damping, at kp = 1e6). Stiffer
#: gains only ask for accelerations the drives' torque limits cut off, and the QP's work grows
#: with them: kp 1e20 took 468 ms a tick (95 % on the fallback), kp 1e100 3.5 s.
MAX_KP = 1.0e6
MAX_KD = 2.0e3
_KP_WHY = ("kp·dt² = 0.25 at the 0.5 ms tick; a stiffer gain asks for accelerations no drive "
           "gives and the solver then takes seconds a tick")
_KD_WHY = "kd·dt = 1 at the 0.5 ms tick (critical damping of kp 1e6); a larger one is unstable"


def bounded(limit: float, why: str, magnitude: bool = False):
    """A validator: the number (or every number of a list) is at most ``limit`` (``magnitude``:
    within ±``limit``), else the error says why that is the limit."""
    bound = f"within ±{limit:g}" if magnitude else f"<= {limit:g}"

    def check(v: Any) -> Any:
        for i, x in enumerate(v if isinstance(v, list) else [v]):
            if isinstance(x, (int, float)) and not isinstance(x, bool) and \
                    (abs(x) if magnitude else x) > limit:
                where = f"[{i}] " if isinstance(v, list) else ""
                raise PydanticCustomError("bound", "{w}must be {bound} (got {got}): {why}",
                                          {"w": where, "bound": bound, "got": show(x),
                                           "why": why})
        return v
    return AfterValidator(check)


def number_problem(x: Any) -> str | None:
    """Why ``x`` is not a finite number (a bool is not one; an integer past float's range is
    said so, not converted), or None when it is one."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return f"must be a number (got {show(x)})"
    try:
        xf = float(x)
    except OverflowError:
        return f"is too large for a number (got {show(x)}; at most 1.8e308)"
    if not math.isfinite(xf):
        return f"must be a finite number (got {show(x)})"
    return None


def _gain(v: Any) -> float | list[float]:
    """A gain: a number or a list of numbers, finite and >= 0 (its length is checked later)."""
    items = v if isinstance(v, list) else [v]
    if isinstance(v, list) and not v:
        raise PydanticCustomError("gain", "must be a number or a non-empty list of numbers")
    for i, x in enumerate(items):
        where = f"[{i}] " if isinstance(v, list) else ""
        why = number_problem(x) or (f"must be >= 0 (got {show(x)})" if float(x) < 0 else None)
        if why:
            raise PydanticCustomError("gain", "{w}{why}", {"w": where, "why": why})
    return [float(x) for x in v] if isinstance(v, list) else float(v)


Gain = Annotated[Any, AfterValidator(_gain), bounded(MAX_KP, _KP_WHY)]  # a stiffness, kp
Damping = Annotated[Any, AfterValidator(_gain), bounded(MAX_KD, _KD_WHY)]  # kd / kv
NonNeg = Annotated[float, Field(ge=0)]
Stiffness = Annotated[float, Field(ge=0), bounded(MAX_KP, _KP_WHY)]  # one kp (avoidance)
DampingGain = Annotated[float, Field(ge=0), bounded(MAX_KD, _KD_WHY)]  # one kv (avoidance)
Positive = Annotated[float, Field(gt=0)]
Vec3 = Annotated[list[float], vector(3)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]


class SpecModel(BaseModel):
    """Every spec: unknown keys are errors, types are strict, numbers finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False,
                              validate_default=False)


# ------------------------------------------------------- registries of tagged specs
def type_tags(model: type[BaseModel]) -> tuple[str, ...]:
    """The ``type`` literal(s) of a spec model: its tags in a discriminated union (none for a
    model without a ``type`` field)."""
    f = model.model_fields.get("type")
    return typing.get_args(f.annotation) if f is not None else ()


def register_tagged(registry: Registry[type[BaseModel]], spec: type[BaseModel]) -> type[BaseModel]:
    """Enter ``spec`` under each of its ``type`` tags in ``registry`` (the task types, the
    trajectory kinds); a tag already taken by another spec is an error."""
    tags = type_tags(spec)
    if not tags:
        raise TypeError(f"{spec.__name__} needs a field type: Literal['<name>']")
    for tag in tags:
        registry.register(tag, spec)
    return spec


def tagged_union(registry: Mapping[str, type[BaseModel]]) -> Any:
    """The discriminated union (on ``type``) of every spec in ``registry``."""
    specs = tuple(dict.fromkeys(registry.values()))
    return Annotated[Union[specs], Field(discriminator="type")]  # type: ignore[valid-type]
