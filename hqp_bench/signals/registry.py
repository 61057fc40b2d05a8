"""The recorded signals: one entry per per-tick array of a run, and the one place they are listed.

Everything that handles a run's per-tick data reads this list instead of naming the signals
itself: the :class:`~hqp_bench.signals.trace.Trace` allocates one array per entry and fills
the entries that ``read`` a field of the controller's tick output
(:class:`~hqp_bench.control.output.ControlOutput`); the MCAP recorder and loader
(:mod:`hqp_bench.io.schema`) put each entry in its ``topic`` (the ``ControllerStatus`` message
is built from the entries recorded there, in this order); the viewer plots the entries with a
``plot``; the figures of merit (:mod:`hqp_bench.runs.metrics`) reduce those with a
``summary``.

Adding a signal is one :func:`register_signal` call (here, or in a module of your own imported
before the run's trace is made) plus its producer: a field of ``ControlOutput`` named by
``read``, or a write of the run loop. ``tests/signals/test_signal_registry.py`` adds one this way
and sees it in the trace, the MCAP file and the loaded trace.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hqp_bench.registry import Registry

__all__ = ["Signal", "Plot", "SIGNALS", "register_signal", "unregister_signal", "signals_in",
           "STAMP", "TOPIC_JOINT_STATES", "TOPIC_STATUS", "TOPIC_EE_POSE", "TOPIC_EE_TARGET",
           "TOPIC_EVENTS"]

# Where a signal is recorded: an MCAP topic, or the header stamp of every per-tick message.
STAMP = "stamp"
TOPIC_JOINT_STATES = "/joint_states"  # sensor_msgs/msg/JointState (fields: the ROS ones)
TOPIC_STATUS = "/hqp/status"  # hqp_bench_msgs/msg/ControllerStatus (fields: this registry's)
TOPIC_EE_POSE = "/hqp/ee_pose"  # geometry_msgs/msg/PoseStamped (position, orientation)
TOPIC_EE_TARGET = "/hqp/ee_target"  # geometry_msgs/msg/PoseStamped
TOPIC_EVENTS = "/hqp/events"  # one message per controller event (not a per-tick signal)

NAN = float("nan")
# The topics of standard ROS messages take their message's fields only.
_FIXED_FIELDS = {TOPIC_JOINT_STATES: ("position", "velocity", "effort"),
                 TOPIC_EE_POSE: ("position", "orientation"),
                 TOPIC_EE_TARGET: ("position", "orientation")}


@dataclass(frozen=True)
class Plot:
    """How the viewer plots a scalar signal in its Diagnostics tab."""

    entity: str  # the Rerun entity under the run's path
    title: str  # the view's title (with its unit)
    scale: float = 1.0  # the plotted value is the signal times this (s -> ms: 1e3)
    policy: str | None = None  # Rerun's aggregation when zoomed out ("max": peaks stay)
    # which scenarios have data for it, for the live view's layout: "" every run, "ee_task"
    # one with an end-effector task, "obstacles" one with obstacles
    needs: str = ""


@dataclass(frozen=True)
class Signal:
    """One per-tick array of a run (row i is tick i)."""

    name: str  # the Trace attribute
    shape: str | int  # "" scalar, "n" one per joint, "T" one per task (by name), or a length
    dtype: str  # numpy dtype of the array
    init: Any  # the value of a row nothing wrote (NaN: no value)
    unit: str  # SI unit ("" none)
    doc: str  # one sentence: the MCAP schema's comment and the docs
    read: str = ""  # the ControlOutput field Trace.record copies ("": the loop writes it)
    held: bool = False  # a realtime tick without a controller step keeps the last row's value
    topic: str = TOPIC_STATUS  # where the recorder puts it (STAMP, a TOPIC_*, "" nowhere)
    field: str = ""  # its field in that topic's message (default: its name)
    msg_type: str = ""  # its ROS 2 type in ControllerStatus (default: from dtype and shape)
    optional: bool = False  # a pose message is written without it (identity orientation)
    plot: Plot | None = None
    summary: tuple[str, str] | None = None  # (RunMetrics figure, "min" | "max" | "mean")

    @property
    def message_field(self) -> str:
        return self.field or self.name

    @property
    def ros_type(self) -> str:
        """The field's type in a ROS 2 message definition."""
        if self.msg_type:
            return self.msg_type
        base = _ROS_TYPES[self.dtype]
        return base if self.shape == "" else f"{base}[]"


_ROS_TYPES = {"f8": "float64", "?": "bool", "u1": "uint8", "i4": "int32", "u4": "uint32"}

#: name -> Signal, in recording order (the ControllerStatus fields follow it)
SIGNALS: Registry[Signal] = Registry("signal")


def register_signal(sig: Signal) -> Signal:
    """Add ``sig`` to the registry (traces made afterwards have its array). Raises ValueError
    for a name or message field that is taken, or a dtype the recorder has no type for."""
    if sig.name in SIGNALS:
        raise ValueError(f"signal {sig.name!r} is registered already")
    if sig.dtype not in _ROS_TYPES:
        raise ValueError(f"signal {sig.name!r}: dtype {sig.dtype!r} is not one of "
                         f"{', '.join(_ROS_TYPES)}")
    if sig.shape not in ("", "n", "T") and not (isinstance(sig.shape, int) and sig.shape > 0):
        raise ValueError(f"signal {sig.name!r}: shape must be '', 'n', 'T' or a length >= 1 "
                         f"(got {sig.shape!r})")
    if sig.plot is not None and sig.shape != "":
        raise ValueError(f"signal {sig.name!r}: only a scalar signal has a plot")
    if sig.summary is not None and sig.summary[1] not in ("min", "max", "mean"):
        raise ValueError(f"signal {sig.name!r}: summary must reduce by min, max or mean "
                         f"(got {sig.summary[1]!r})")
    fixed = _FIXED_FIELDS.get(sig.topic)
    if fixed is not None and sig.message_field not in fixed:
        raise ValueError(f"signal {sig.name!r}: {sig.topic} has the fields {', '.join(fixed)} "
                         f"only (a new signal goes to {TOPIC_STATUS})")
    if sig.topic not in (STAMP, "", TOPIC_STATUS) and fixed is None:
        raise ValueError(f"signal {sig.name!r}: topic {sig.topic!r} is not recorded (one of "
                         f"{TOPIC_STATUS}, {', '.join(_FIXED_FIELDS)}, 'stamp' or '')")
    if sig.topic and sig.topic != STAMP:
        taken = {s.message_field for s in signals_in(sig.topic)}
        if sig.message_field in taken or sig.message_field in ("header", "stack_size"):
            raise ValueError(f"signal {sig.name!r}: field {sig.message_field!r} of "
                             f"{sig.topic} is taken")
    return SIGNALS.register(sig.name, sig)


def unregister_signal(name: str) -> None:
    """Remove a signal (a test's own); traces made afterwards have no array for it."""
    SIGNALS.unregister(name)


def signals_in(topic: str) -> list[Signal]:
    """The signals recorded in ``topic``, in registry order."""
    return [s for s in SIGNALS.values() if s.topic == topic]


def _builtin() -> None:
    S = Signal
    for sig in (
        S("t", "", "f8", NAN, "s", "Simulated time since the start of the run.", topic=STAMP),
        S("q", "n", "f8", NAN, "rad", "Measured joint positions.", topic=TOPIC_JOINT_STATES,
          field="position"),
        S("qd", "n", "f8", NAN, "rad/s", "Measured joint velocities.",
          topic=TOPIC_JOINT_STATES, field="velocity"),
        S("tau", "n", "f8", NAN, "N m", "Torque commanded to the drives on this tick.",
          read="tau", topic=TOPIC_JOINT_STATES, field="effort"),
        # recorded as the status message's `tasks` / `stack_size` (Trace.stacks holds them)
        S("stack_id", "", "i4", 0, "", "Index of this tick's structural stack in the run's "
          "stacks.", held=True, field="tasks"),
        S("beta", "T", "f8", NAN, "", "Activation beta of each entry of tasks (NaN: not in use "
          "this tick).", read="betas", field="activation"),
        S("task_error", "T", "f8", NAN, "", "Task-error norm of each entry of tasks (NaN: not "
          "in use this tick).", read="errors"),
        S("n_qp", "", "i4", 0, "", "Number of QPs solved this tick.", read="n_qp",
          msg_type="uint32"),
        S("solve_time", "", "f8", NAN, "s", "Wall-clock time of the controller step (NaN: no "
          "step ran).", read="solve_time",
          plot=Plot("controller_time", "Controller time per tick [ms]", 1e3, "max")),
        S("status", "", "u1", 0, "", "0 solved, 1 max_iter, 2 infeasible, 3 numerical "
          "(hqp_bench.qp.problem.HQPStatus).", read="status", held=True),
        S("fallback", "", "?", False, "", "The controller fell back to its safe torque this "
          "tick.", read="fallback", held=True),
        S("saturated", "", "?", False, "", "At least one drive saturated this tick."),
        S("deadline_missed", "", "?", False, "", "Realtime runs: no new torque reached the "
          "drives by this tick's deadline, so they held the previous one (always false in the "
          "default, unpaced simulation)."),
        S("manipulability", "", "f8", NAN, "", "Yoshikawa manipulability of the EE Jacobian "
          "(NaN without an EE task).",
          plot=Plot("manipulability", "Manipulability (Yoshikawa)", needs="ee_task"),
          summary=("min_manipulability", "min")),
        S("min_obstacle_distance", "", "f8", NAN, "m", "Smallest arm-obstacle distance (NaN "
          "when there are no obstacles).", read="min_obstacle_distance",
          plot=Plot("obstacle_distance", "Min. obstacle distance [m]", needs="obstacles"),
          summary=("min_obstacle_distance", "min")),
        S("tau_applied", "n", "f8", NAN, "N m", "Torque after the drives' saturation, joint "
          "order of /joint_states.", field="effort_applied"),
        S("loop_time", "", "f8", NAN, "s", "Wall-clock time of this tick of the run loop: the "
          "plant step, the controller step and the recording's share (NaN: a paced run, whose "
          "ticks wait for the clock)."),
        S("ee_pos", 3, "f8", NAN, "m", "End-effector position (the controller's model).",
          topic=TOPIC_EE_POSE, field="position"),
        S("ee_quat", 4, "f8", NAN, "", "End-effector orientation, w x y z.",
          topic=TOPIC_EE_POSE, field="orientation"),
        S("ee_target", 3, "f8", NAN, "m", "The EE task's target position (ticks with an EE "
          "task only).", topic=TOPIC_EE_TARGET, field="position"),
        S("ee_target_quat", 4, "f8", NAN, "", "The EE task's held target orientation R_ref, "
          "w x y z.", topic=TOPIC_EE_TARGET, field="orientation", optional=True),
    ):
        register_signal(sig)


_builtin()
