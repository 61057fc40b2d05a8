"""The scenario schema (pydantic, ``extra="forbid"``, strict types, finite numbers): everything
that is checked without the model. The task types and avoidance kinds come from their
registries (:mod:`hqp_bench.tasks.registry`, :mod:`hqp_bench.limits.avoidance`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Union

import mujoco
import numpy as np
from pydantic import Field, PrivateAttr

import hqp_bench.limits  # noqa: F401  (registers the built-in avoidance kinds)
import hqp_bench.tasks  # noqa: F401  (registers the built-in task types)
from hqp_bench.limits.avoidance import avoidance_spec_model
from hqp_bench.model.robot import DEFAULT_MODEL
from hqp_bench.qp.backends import DEFAULT_BACKEND, backend_names
from hqp_bench.kernels.build import CORES  # (imports no numba: the kernel loads on first use)
from hqp_bench.qp.damping import BAND, LAMBDA_MAX, TransitionDamping
from hqp_bench.scenario.drives import DrivesSpec
from hqp_bench.scenario.mjcf import _compile
from hqp_bench.spec_base import Name, NonNeg, Positive, Vec3, bounded
from hqp_bench.spec_base import SpecModel as _Model
from hqp_bench.spec_base import vector as _vec
from hqp_bench.tasks.registry import task_spec_union
from hqp_bench.transition.strategies import STRATEGIES
from hqp_bench.transition.profiles import PROFILES

BACKENDS = backend_names()  # the registered QP backends (hqp_bench.qp.backends)
MAX_DURATION = 3600.0  # s; a trace preallocates every tick (7.2 M ticks at 2 kHz)
MIN_DURATION = 0.0005  # s: one tick of the 2 kHz plant (a run of no tick has nothing to report)
EVENT_KINDS = ("stack", "insert", "remove", "replace", "swap")
# bounds of what can run (issue 33): beyond them a run is not slow but meaningless or broken
MAX_NOISE_STD = 0.1  # rad
_NOISE_WHY = ("a joint encoder's noise is micro-radians; 0.1 rad (5.7°) std already makes "
              "the measured state noise, and 1e300 overflows the state")
MAX_PUSH_FORCE = 1.0e4  # N per axis
_FORCE_WHY = "10 kN is over 300 times the Panda's 3 kg payload's weight; a larger push overflows the state"


#: one item of ``tasks``: the tagged union of every registered task type (hqp_bench.tasks.registry)
TaskSpec = task_spec_union()


# ---------------------------------------------------------------- events
class EventSpec(_Model):
    """One timed stack change: exactly one of stack / insert / remove / replace / swap."""

    t: NonNeg
    duration: NonNeg  # > 0 unless the strategy is abrupt (checked later)
    profile: Literal[tuple(sorted(PROFILES))] = "smoothstep"  # type: ignore[valid-type]
    strategy: Literal[STRATEGIES] | None = None  # type: ignore[valid-type]  # None: controller.strategy
    label: str = ""
    stack: Annotated[list[str], Field(min_length=1)] | None = None
    insert: str | None = None
    level: Annotated[int, Field(ge=0)] | None = None  # with insert; default 0 (the top)
    remove: str | None = None
    replace: str | None = None
    with_: str | None = Field(None, alias="with")
    swap: Annotated[list[str], _vec(2)] | None = None

    @property
    def kind(self) -> str:
        for k in EVENT_KINDS:
            if getattr(self, k) is not None:
                return k
        raise ValueError("event without a kind")  # excluded by validation

    @property
    def edit_args(self) -> tuple:
        """The arguments of the stack edit (:mod:`hqp_bench.control.stack_edits`) of an insert, remove,
        replace or swap event: ``stack_edits.apply(ev.kind, stack, ev.edit_args)``."""
        return {"insert": lambda: (self.insert, self.level or 0), "remove": lambda: (self.remove,),
                "replace": lambda: (self.replace, self.with_),
                "swap": lambda: tuple(self.swap)}[self.kind]()


# ---------------------------------------------------------------- avoidance
#: ``avoidance``: one optional key per registered avoidance kind (hqp_bench.limits.avoidance)
AvoidanceSpec = avoidance_spec_model(_Model)


# ---------------------------------------------------------------- obstacles
Rgba = Annotated[list[Annotated[float, Field(ge=0, le=1)]], _vec(4)]


class _ObstacleSpec(_Model):
    name: Name
    rgba: Rgba = [0.85, 0.3, 0.2, 0.6]


class SphereSpec(_ObstacleSpec):
    type: Literal["sphere"]
    pos: Vec3
    radius: Positive


class SegmentSpec(_ObstacleSpec):
    """Capsule or cylinder between two points (MuJoCo ``fromto``)."""

    type: Literal["capsule", "cylinder"]
    from_: Vec3 = Field(alias="from")
    to: Vec3
    radius: Positive


class BoxSpec(_ObstacleSpec):
    type: Literal["box"]
    pos: Vec3
    size: Annotated[list[Positive], _vec(3)]  # half-extents, m
    euler_deg: Vec3 = [0.0, 0.0, 0.0]  # intrinsic x-y-z (MuJoCo's default eulerseq)


ObstacleSpec = Annotated[Union[SphereSpec, SegmentSpec, BoxSpec], Field(discriminator="type")]


# ---------------------------------------------------------------- the rest
class InitialSpec(_Model):
    """Exactly one of ``keyframe``, ``q`` (rad), ``q_deg`` (degrees)."""

    keyframe: str | None = None
    q: list[float] | None = None
    q_deg: list[float] | None = None


class TransitionDampingSpec(_Model):
    """Damped least squares in a transition's cascades near a rank loss (hqp_bench.qp.damping;
    docs/transitions.md, "Damping near a rank loss")."""

    lambda_max: Annotated[float, Field(ge=0, le=10)] = LAMBDA_MAX  # 0: exact cascades
    band: Annotated[float, Field(gt=0, lt=1)] = BAND  # σ below band · max(1, σ_max) is damped

    def damping(self) -> TransitionDamping:
        return TransitionDamping(self.lambda_max, self.band)


class ControllerSpec(_Model):
    backend: Literal[BACKENDS] = DEFAULT_BACKEND  # type: ignore[valid-type]
    core: Literal[CORES] = "compiled"  # type: ignore[valid-type]  # the cascade's implementation
    torque_limits: bool = True
    strategy: Literal[STRATEGIES] = "continuous"  # type: ignore[valid-type]
    on_fault: Literal["continue", "stop"] = "continue"  # safe fallback, or end the run cleanly
    realtime: bool = False  # pace at wall-clock 2 kHz with deadlines (docs/plant.md)
    transition_damping: TransitionDampingSpec = TransitionDampingSpec()


class PushSpec(_Model):
    """An external force (N, world frame) at a body's centre of mass during [t, t + duration)."""

    t: NonNeg
    duration: Positive
    body: str
    force: Annotated[Vec3, bounded(MAX_PUSH_FORCE, _FORCE_WHY, magnitude=True)]


class PlantSpec(_Model):
    """Plant realism options (kept for the plant; see docs/scenarios.md)."""

    noise_std: Annotated[float, Field(ge=0), bounded(MAX_NOISE_STD, _NOISE_WHY)] = 0.0  # rad
    seed: Annotated[int, Field(ge=0)] = 0  # of the noise generator (sweeps: --seeds)
    delay_ticks: Annotated[int, Field(ge=0, le=1000)] = 0
    friction: bool = False  # the identified Gaz et al. joint friction
    pushes: list[PushSpec] = []


class Scenario(_Model):
    """A validated scenario. ``text``: its YAML after overrides; ``source``: the file."""

    name: Annotated[str, Field(pattern=r"^[a-z0-9_-]+$")]
    description: str = ""
    model: str = "panda"
    duration: Annotated[float, Field(ge=MIN_DURATION, le=MAX_DURATION)]  # at least one tick
    initial: InitialSpec = InitialSpec(keyframe="ready")
    controller: ControllerSpec = ControllerSpec()
    plant: PlantSpec = PlantSpec()
    drives: DrivesSpec = DrivesSpec()
    tasks: Annotated[list[TaskSpec], Field(min_length=1)]
    stack: Annotated[list[str], Field(min_length=1)]
    events: list[EventSpec] = []
    avoidance: AvoidanceSpec = AvoidanceSpec()
    obstacles: list[ObstacleSpec] = []

    _source: str = PrivateAttr("<string>")
    _text: str = PrivateAttr("")
    _overrides: tuple[str, ...] = PrivateAttr(())
    _model_path: Path = PrivateAttr(DEFAULT_MODEL)
    _q0: np.ndarray = PrivateAttr(None)
    _drive_limits: object = PrivateAttr(None)
    _joint_index: dict[str, int] = PrivateAttr(default_factory=dict)

    # ------------------------------------------------------------ derived facts
    @property
    def source(self) -> str:
        """The scenario file (``<string>`` when parsed from text)."""
        return self._source

    @property
    def text(self) -> str:
        """The scenario YAML after overrides (the file's own text when there were none)."""
        return self._text

    @property
    def overrides(self) -> tuple[str, ...]:
        return self._overrides

    @property
    def model_path(self) -> Path:
        """The resolved MJCF file."""
        return self._model_path

    @property
    def q0(self) -> np.ndarray:
        """The initial configuration (rad)."""
        return self._q0.copy()

    @property
    def drive_limits(self):
        """The plant's drive limits (:class:`~hqp_bench.model.drives.DriveLimits`): the
        ``drives`` key applied to the model's limit profile."""
        return self._drive_limits

    def joint_index(self, name: str) -> int:
        """0-based index (into q) of a joint named in the YAML (``joint1`` -> 0)."""
        return self._joint_index[name]

    def task(self, name: str):
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)

    @property
    def obstacle_names(self) -> list[str]:
        return [o.name for o in self.obstacles]

    def compile_model(self) -> mujoco.MjModel:
        """A fresh MjModel: the scenario's model with its obstacles added as world geoms."""
        return _compile(self._model_path, self.obstacles)


__all__ = ["Scenario", "EventSpec", "ControllerSpec", "InitialSpec", "PlantSpec", "PushSpec", "DrivesSpec", "AvoidanceSpec", "ObstacleSpec", "SphereSpec", "SegmentSpec", "BoxSpec", "TaskSpec", "EVENT_KINDS", "MAX_DURATION", "BACKENDS"]
