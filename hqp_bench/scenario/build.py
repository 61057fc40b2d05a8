"""Turn a validated :class:`~hqp_bench.scenario.schema.Scenario` into a plant and a controller.

``build(scenario)`` compiles the model with the scenario's obstacles, creates the plant at the
initial configuration, the controller's model, the tasks, the avoidance sources, the controller
with the initial stack, and queues every event as a controller request in order.
``build(scenario, abrupt=True)`` is the paper's "without transition" variant of the same
experiment: every event uses the ``abrupt`` strategy and every avoidance source its abrupt
variant (rows inserted with β = 1 as soon as they are present).

The plant options of the scenario (``scenario.plant``: noise, delay, friction, pushes) are
passed to the :class:`~hqp_bench.model.plant.MujocoPlant` (``docs/plant.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from hqp_bench.control import stack_edits
from hqp_bench.control.controller import Controller, TransitionRequest
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import RobotModel
from hqp_bench.scenario.schema import Scenario
from hqp_bench.tasks import Task
from hqp_bench.tasks.base import TracksSiteTarget
from hqp_bench.limits.avoidance import AvoidanceContext, make_avoidance
from hqp_bench.tasks.registry import ModelFacts, TaskSpecBase


@dataclass
class Built:
    """Everything a run needs, made from one scenario."""

    plant: MujocoPlant
    controller: Controller
    duration: float
    ee_task: str | None  # the first pose-tracking task (for the trace's EE diagnostics), or None
    model: mujoco.MjModel  # compiled, obstacles included (the plant's model)
    soft_limits: tuple[np.ndarray, np.ndarray] | None  # (q_min, q_max) of joint-limit avoidance
    obstacles: list[str]  # obstacle geom names
    scenario: Scenario
    robot: RobotModel
    requests: list[TransitionRequest] = field(default_factory=list)  # the queued events, in order
    abrupt: bool = False


def make_task(spec: TaskSpecBase, model: ModelFacts) -> Task:
    """The runtime task of one (validated) task spec: its registered type builds it."""
    shape = spec.shape(model)
    return spec.make(model, spec.trajectory.make(shape.trajectory_dim))


def build(scenario: Scenario, abrupt: bool = False) -> Built:
    """Plant, controller (events queued) and metadata of a validated scenario."""
    model = scenario.compile_model()
    ps = scenario.plant
    plant = MujocoPlant(model, q0=scenario.q0, noise_std=ps.noise_std, noise_seed=ps.seed,
                        delay_ticks=ps.delay_ticks,
                        friction=ps.friction, pushes=list(ps.pushes),
                        drives=scenario.drive_limits)
    robot = RobotModel(model)
    facts = ModelFacts.of(model)
    tasks = [make_task(spec, facts) for spec in scenario.tasks]

    ctx = AvoidanceContext(model, facts, scenario.tasks, scenario.obstacle_names, robot=robot,
                           abrupt=abrupt)
    avoidance, singularity = make_avoidance(scenario.avoidance, ctx)
    jl = scenario.avoidance.joint_limits
    soft = jl.soft_limits(ctx) if jl is not None and jl.enabled else None

    cs = scenario.controller
    default_strategy = "abrupt" if abrupt else cs.strategy
    controller = Controller(robot, tasks, list(scenario.stack), backend=cs.backend, core=cs.core,
                            torque_limits=cs.torque_limits, strategy=default_strategy,
                            on_fault=cs.on_fault,
                            avoidance=avoidance, singularity=singularity,
                            transition_damping=cs.transition_damping.damping())
    requests = []
    for ev in scenario.events:
        kw = dict(profile=ev.profile, strategy="abrupt" if abrupt else (ev.strategy or cs.strategy),
                  label=ev.label)
        new = (list(ev.stack) if ev.kind == "stack"
               else stack_edits.apply(ev.kind, controller.planned_stack, ev.edit_args))
        req = controller.request(new, ev.t, ev.duration, **kw)
        requests.append(req)

    # the first task that tracks a full pose target (its target is the trace's EE target)
    ee_task = next((t.name for t in tasks if isinstance(t, TracksSiteTarget) and t.pose_target),
                   None)
    return Built(plant=plant, controller=controller, duration=scenario.duration, ee_task=ee_task,
                 model=model, soft_limits=soft, obstacles=scenario.obstacle_names,
                 scenario=scenario, robot=robot, requests=requests, abrupt=abrupt)


__all__ = ["Built", "build", "make_task"]
