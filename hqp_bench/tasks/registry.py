"""The task-type registry: what the YAML ``type:`` of a task can be.

A task type is one module holding its :class:`~hqp_bench.tasks.base.Task` and its spec, a
subclass of :class:`TaskSpecBase` with a ``type: Literal["<name>"]`` field, registered with
:func:`register_task_type`. The scenario schema (the tagged union of every registered spec), its
model-dependent checks, :mod:`hqp_bench.scenario.build` and the docs' list of types all read
:data:`TASK_TYPES`; an unknown ``type`` lists the registered ones. ``docs/architecture.md`` walks
through adding one.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import mujoco
from pydantic import AfterValidator

from hqp_bench.registry import Registry
from hqp_bench.spec_base import (Damping, Gain, Name, SpecModel, SpecProblem, register_tagged,
                                 reserved_name_problem, tagged_union, unknown)
from hqp_bench.trajectory import HoldSpec, trajectory_spec_union

if typing.TYPE_CHECKING:
    from hqp_bench.tasks.base import Task
    from hqp_bench.trajectory import Trajectory

__all__ = ["TASK_TYPES", "TaskSpecBase", "ModelFacts", "TaskShape", "SpecProblem",
           "register_task_type", "task_spec_union", "task_type_names"]


def _not_reserved(name: str) -> str:
    if (why := reserved_name_problem(name)) is not None:
        raise ValueError(why)
    return name


#: a task's name: the name pattern, and not the avoidance level's
TaskName = Annotated[Name, AfterValidator(_not_reserved)]

#: one task's ``trajectory`` key: the tagged union of every registered trajectory kind
TrajectorySpec = trajectory_spec_union()


@dataclass(frozen=True)
class ModelFacts:
    """What a task spec may ask of the (compiled) model: dimension and names."""

    n: int  # joints (= nv)
    joint_names: tuple[str, ...]  # by joint index
    joint_index: dict[str, int]  # joint name -> index into q
    sites: tuple[str, ...]

    @classmethod
    def of(cls, m: mujoco.MjModel) -> "ModelFacts":
        names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in range(m.njnt))
        return cls(n=m.nv, joint_names=names,
                   joint_index={n: int(m.jnt_qposadr[j]) for j, n in enumerate(names) if n},
                   sites=tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) or ""
                               for i in range(m.nsite)))

    def check_site(self, site: str, key: str = "site") -> None:
        """Raise the standard problem for a site the model does not have."""
        if site not in self.sites:
            raise SpecProblem((key,), unknown("site", site, self.sites))


@dataclass(frozen=True)
class TaskShape:
    """The sizes a task spec implies on a model: rows, trajectory values, gain values; and the
    joints that ``target`` / ``target_deg`` values refer to (``None``: the type has no target)."""

    dim: int
    trajectory_dim: int
    gain_dim: int
    target_joints: tuple[int, ...] | None = None


class TaskSpecBase(SpecModel):
    """Keys every task type has. Subclasses add ``type: Literal["<name>"]`` and their own keys,
    and implement :meth:`shape` (model-dependent checks) and :meth:`make` (the runtime task)."""

    #: trajectory offsets are angles (rad; ``offset_deg`` allowed), not metres
    angular: ClassVar[bool] = False
    #: allowed trajectory types (None: every registered one)
    trajectories: ClassVar[tuple[str, ...] | None] = None

    name: TaskName
    kp: Gain = 400.0  # hqp_bench.tasks default
    kd: Damping | None = None  # None: 2 sqrt(kp) (critically damped)
    trajectory: TrajectorySpec = HoldSpec(type="hold")

    def shape(self, model: ModelFacts) -> TaskShape:
        """Check the model-dependent keys (raise :class:`SpecProblem`); return the sizes."""
        raise NotImplementedError

    def make(self, model: ModelFacts, trajectory: "Trajectory") -> "Task":
        """The runtime task (``trajectory`` already built with ``shape().trajectory_dim``)."""
        raise NotImplementedError


#: the registered task types by their YAML ``type`` name, in registration order
TASK_TYPES: Registry[type[TaskSpecBase]] = Registry("task type")


def register_task_type(spec: type[TaskSpecBase]) -> type[TaskSpecBase]:
    """Class decorator: make ``spec`` (a :class:`TaskSpecBase` with a ``type`` literal) a task
    type of the scenario files."""
    if not (isinstance(spec, type) and issubclass(spec, TaskSpecBase)):
        raise TypeError(f"{spec!r} is not a TaskSpecBase subclass")
    return register_tagged(TASK_TYPES, spec)


def task_type_names() -> tuple[str, ...]:
    return tuple(TASK_TYPES)


def task_spec_union() -> Any:
    """The tagged union of every registered task spec (the schema of one ``tasks`` item)."""
    return tagged_union(TASK_TYPES)
