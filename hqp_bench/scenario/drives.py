"""The scenario's ``drives:`` key: which limit profile the plant's drives use, limits changed
from it, and which reflexes trip (docs/plant.md, "Drives and reflexes")."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator
from pydantic_core import PydanticCustomError

from hqp_bench.model.drives import REFLEX_KINDS, REFLEX_UNITS, DriveLimits
from hqp_bench.robots import ROBOTS, RobotDescription
from hqp_bench.spec_base import SpecModel, SpecProblem, number_problem, show
from hqp_bench.spec_base import unknown as _unknown


#: the override that turns the drives' reflexes off (the drives still saturate): for runs that
#: measure the controller's whole torque, which a reflex would cut short at its first step
REFLEXES_OFF = "drives.reflexes=false"


def _limit_value(v: Any) -> float | list[float]:
    """A limit: one finite number > 0 (every joint) or a non-empty list of them (per joint)."""
    items = v if isinstance(v, list) else [v]
    if isinstance(v, list) and not v:
        raise PydanticCustomError("limit", "must be a number or a list of one number per joint")
    for i, x in enumerate(items):
        where = f"[{i}] " if isinstance(v, list) else ""
        if number_problem(x) or x <= 0:
            raise PydanticCustomError("limit", "{w}must be a finite number > 0",
                                      {"w": where})
    return [float(x) for x in v] if isinstance(v, list) else float(v)


def _reflexes(v: Any) -> bool | list[str]:
    """true, false, or a list of reflex kinds."""
    if isinstance(v, bool):
        return v
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise PydanticCustomError("reflexes", "must be true, false or a list of reflexes ({k})",
                                  {"k": ", ".join(REFLEX_KINDS)})
    for x in v:
        if x not in REFLEX_UNITS:
            raise PydanticCustomError("reflexes", "unknown reflex {got} (choose from {k})",
                                      {"k": ", ".join(REFLEX_KINDS), "got": show(x)})
    return v


LimitValue = Annotated[Any, AfterValidator(_limit_value)]  # one value, or one per joint
Reflexes = Annotated[Any, AfterValidator(_reflexes)]


class DrivesSpec(SpecModel):
    """``profile``: a registered robot's limit profile (default: the model's robot's).
    ``reflexes``: true (the profile's), false (none: torque saturation only) or the list of
    checked kinds. ``torque_rate`` (Nm/s), ``velocity`` (rad/s), ``acceleration`` (rad/s²),
    ``jerk`` (rad/s³): one value or one per joint, replacing the profile's."""

    profile: str | None = None
    reflexes: Reflexes = True
    torque_rate: LimitValue | None = None
    velocity: LimitValue | None = None
    acceleration: LimitValue | None = None
    jerk: LimitValue | None = None

    def limits(self, robot: RobotDescription | None, model_name: str, nv: int,
               torque: tuple[float, ...]) -> DriveLimits:
        """The drive limits for a model of ``nv`` joints whose own robot is ``robot`` (None:
        unregistered) and whose actuators saturate at ``torque``; SpecProblem (path relative to
        ``drives``) for a profile or a limit that does not fit."""
        if self.profile is not None:
            if self.profile not in ROBOTS:
                raise SpecProblem(("profile",), _unknown("limit profile", self.profile,
                                                         sorted(ROBOTS)).replace("the model has",
                                                                                 "profiles"))
            robot = ROBOTS[self.profile]
            if robot.limits.n != nv:
                raise SpecProblem(("profile",), f"the {self.profile} profile has limits for "
                                  f"{robot.limits.n} joints; the model {model_name!r} has {nv}")
        base = robot.limits if robot is not None else DriveLimits(torque=torque)
        given = {k: getattr(self, k) for k in REFLEX_KINDS if getattr(self, k) is not None}
        for kind, v in given.items():
            if isinstance(v, list) and len(v) != nv:
                raise SpecProblem((kind,), f"needs one value or {nv} values, one per joint "
                                  f"(got {len(v)})")
        if self.reflexes is False:
            reflexes: tuple[str, ...] = ()
        elif self.reflexes is True:
            reflexes = base.reflexes
        else:
            reflexes = tuple(dict.fromkeys(self.reflexes))
        for kind in reflexes:
            if getattr(base, kind) is None and kind not in given:
                why = (f"the {robot.name} profile has no {kind} limit" if robot is not None else
                       f"the model {model_name!r} has no limit profile (give drives.profile, "
                       f"one of {', '.join(sorted(ROBOTS))})")
                raise SpecProblem(("reflexes",), f"the {kind} reflex needs a {kind} limit "
                                  f"({REFLEX_UNITS[kind]}): {why}, so give drives.{kind}")
        return base.with_changes(reflexes=reflexes, **given)


__all__ = ["DrivesSpec"]
