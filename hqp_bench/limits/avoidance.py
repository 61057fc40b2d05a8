"""State-driven avoidance rows (paper Sec. IV): what a joint-limit or obstacle constraint gives.

Avoidance constraints are 1-row inequalities that appear when the robot comes near a limit and
disappear when it moves away. Each tick every avoidance source returns the rows that are
*present* with their activation β in [0, 1]; the controller stacks them into one level at the
top of the stack and blends every row with eq. 11 against the solution of the stack without
that level. A row is present from the moment its activation leaves 0 until the state has moved
back past a hysteresis margin, so a row never appears and vanishes on alternate ticks.

Avoidance kinds are a registry, like task types: a kind is one module with its source and its
spec (an :class:`AvoidanceKindSpec` with the YAML key under ``avoidance:``, ``check`` for the
model-dependent checks and ``make`` for the sources), registered with
:func:`register_avoidance_kind`. The scenario's ``avoidance`` schema
(:func:`avoidance_spec_model`), its checks and :mod:`hqp_bench.scenario.build` read
:data:`AVOIDANCE_KINDS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import mujoco
import numpy as np
from pydantic import create_model

from hqp_bench.registry import Registry
from hqp_bench.spec_base import SpecModel
from hqp_bench.transition.profiles import smoothstep

if TYPE_CHECKING:
    from hqp_bench.model.robot import RobotModel
    from hqp_bench.tasks.registry import ModelFacts, TaskSpecBase


@dataclass(slots=True)
class AvoidanceRow:
    """``lower <= J q̈ + Jdqd <= upper`` with activation ``beta``; ``key`` names it uniquely."""

    key: str
    J: np.ndarray  # (n,)
    Jdqd: float
    lower: float
    upper: float
    beta: float


class AvoidanceSource(ABC):
    """What the controller's avoidance level asks of a source (joint limits, obstacles).

    ``rows`` returns the rows present at the robot model's state with their activation;
    ``min_distance`` is the smallest distance (m) the source measured on its last ``rows`` call,
    NaN for a source that measures no distance (it then does not count towards the trace's
    ``min_obstacle_distance``).
    """

    name: str
    min_distance: float = float("nan")

    @abstractmethod
    def rows(self, robot: "RobotModel", t: float) -> list[AvoidanceRow]:
        """The present rows (with β) at time ``t``."""

    def use_compiled(self, kernel) -> None:
        """The controller runs the compiled core: ``kernel`` is its row assembly module
        (``hqp_bench.kernels.rows``), for a source that has a compiled part."""


def activation_ramp(u: float) -> float:
    """Smoothstep of the depth ``u`` into an activation buffer (0 at its edge, 1 at the limit)."""
    return smoothstep(u)


class Hysteresis:
    """Present once ``u > 0``; absent again only after ``u < -margin`` (u: depth into the buffer)."""

    def __init__(self, margin: float) -> None:
        self.margin = margin
        self.present: set[str] = set()

    def update(self, key: str, u: float) -> bool:
        if u > 0.0:
            self.present.add(key)
        elif u < -self.margin:
            self.present.discard(key)
        return key in self.present


# ---------------------------------------------------------------- the registry of kinds
@dataclass
class AvoidanceContext:
    """What an avoidance kind's spec may ask of the scenario: the compiled model (obstacles
    included), its joint facts and ranges, the tasks, the obstacle names; for ``make`` also the
    controller's robot model and whether the run is the abrupt variant."""

    model: mujoco.MjModel
    facts: "ModelFacts"
    tasks: Sequence["TaskSpecBase"]
    obstacles: Sequence[str]
    robot: "RobotModel | None" = None  # make only
    abrupt: bool = False  # make only

    @property
    def q_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The model's joint ranges (rad), copies of ``jnt_range``: (lower, upper)."""
        return self.model.jnt_range[:, 0].copy(), self.model.jnt_range[:, 1].copy()

    @property
    def limited(self) -> np.ndarray:
        return self.model.jnt_limited.astype(bool)


class AvoidanceKindSpec(SpecModel):
    """The YAML spec of one avoidance kind, the value of ``avoidance.<key>``.

    ``slot``: ``"rows"`` for an :class:`AvoidanceSource` (the controller's avoidance level) or
    ``"split"`` for a singularity split of one task (the controller's ``singularity``)."""

    key: ClassVar[str]
    slot: ClassVar[Literal["rows", "split"]] = "rows"

    enabled: bool = True

    def check(self, ctx: AvoidanceContext) -> None:
        """Model-dependent checks; raise :class:`~hqp_bench.spec_base.SpecProblem` (path relative
        to ``avoidance.<key>``)."""

    def make(self, ctx: AvoidanceContext) -> list[Any]:
        """The runtime sources (none when disabled)."""
        raise NotImplementedError

    @classmethod
    def make_absent(cls, ctx: AvoidanceContext) -> list[Any]:
        """The sources when the scenario has no ``avoidance.<key>`` (default: none)."""
        return []


#: the registered avoidance kinds by their key under ``avoidance:``, in registration order
#: (sealed once the ``avoidance`` schema is assembled: later kinds could not join it)
AVOIDANCE_KINDS: Registry[type[AvoidanceKindSpec]] = Registry("avoidance kind")


def register_avoidance_kind(spec: type[AvoidanceKindSpec]) -> type[AvoidanceKindSpec]:
    """Class decorator: make ``spec`` the schema of ``avoidance.<spec.key>``.

    Kinds register when their module is imported, before the scenario schema is assembled
    (importing :mod:`hqp_bench.scenario.schema` assembles it); registering later raises."""
    if not (isinstance(spec, type) and issubclass(spec, AvoidanceKindSpec)):
        raise TypeError(f"{spec!r} is not an AvoidanceKindSpec subclass")
    key = getattr(spec, "key", None)
    if not isinstance(key, str) or not key:
        raise TypeError(f"{spec.__name__} needs a class variable key: ClassVar[str]")
    return AVOIDANCE_KINDS.register(key, spec)


def avoidance_spec_model(base: type[SpecModel] = SpecModel) -> type[SpecModel]:
    """The schema of the ``avoidance`` mapping: one optional key per registered kind."""
    AVOIDANCE_KINDS.seal("the scenario schema was assembled: import its module before "
                         "hqp_bench.scenario")
    fields: dict[str, Any] = {key: (spec | None, None) for key, spec in AVOIDANCE_KINDS.items()}
    return create_model("AvoidanceSpec", __base__=base, **fields)


def make_avoidance(avoidance: Any, ctx: AvoidanceContext) -> tuple[list[Any], list[Any]]:
    """Every kind's sources from a validated ``avoidance`` spec: (rows sources, splits), in
    registration order."""
    rows: list[Any] = []
    splits: list[Any] = []
    for key, kind in AVOIDANCE_KINDS.items():
        spec = getattr(avoidance, key)
        made = kind.make_absent(ctx) if spec is None else spec.make(ctx)
        (splits if kind.slot == "split" else rows).extend(made)
    return rows, splits
