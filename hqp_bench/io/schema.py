"""The MCAP layout of a recording: the ROS 2 message definitions and their fixed CDR layouts.

One ``ros2msg`` schema per message type (:data:`SCHEMAS`), one channel per topic
(:data:`CHANNELS`); :class:`Layout` packs and unpacks a batch of messages of one fixed layout
as an ``(n, size)`` byte array. Used by the encoder (:mod:`hqp_bench.io.encoder`) and the
loader (:mod:`hqp_bench.io.loader`).
"""

from __future__ import annotations

import struct
from typing import Any, Sequence

import numpy as np

from hqp_bench.signals.registry import (TOPIC_EE_POSE, TOPIC_EE_TARGET, TOPIC_EVENTS,
                                        TOPIC_JOINT_STATES, TOPIC_STATUS)

__all__ = ["SCHEMAS", "CHANNELS", "FRAME_ID", "Layout", "joint_state_layout", "status_layout",
           "pose_layout", "encode_event", "TOPIC_JOINT_STATES", "TOPIC_STATUS", "TOPIC_EVENTS",
           "TOPIC_EE_POSE", "TOPIC_EE_TARGET"]

FRAME_ID = "world"

# --------------------------------------------------------------------------- message definitions
_SEP = "=" * 80 + "\n"

_TIME_MSG = "int32 sec\nuint32 nanosec\n"
_HEADER_MSG = (
    "# Standard metadata for higher-level stamped data types.\n"
    "builtin_interfaces/Time stamp\n"
    "string frame_id\n"
)
_HEADER_DEPS = (
    f"{_SEP}MSG: std_msgs/Header\n{_HEADER_MSG}"
    f"{_SEP}MSG: builtin_interfaces/Time\n{_TIME_MSG}"
)

JOINT_STATE_MSG = (
    "# State of a set of torque-controlled joints (ROS 2 sensor_msgs/msg/JointState).\n"
    "std_msgs/Header header\n"
    "string[] name\n"
    "float64[] position\n"
    "float64[] velocity\n"
    "float64[] effort\n"
)

CONTROLLER_STATUS_MSG = (
    "# Per-tick diagnostics of the hqp_bench hierarchical-QP inverse-dynamics controller.\n"
    "# header.stamp: simulated time since the start of the run.\n"
    "std_msgs/Header header\n"
    "# Tasks of this tick: the structural stack (highest priority first), then the tasks in use\n"
    "# outside it during a transition (being inserted or removed), in task-declaration order.\n"
    "string[] tasks\n"
    "# The first stack_size entries of tasks are the structural stack.\n"
    "uint32 stack_size\n"
    "# Activation beta of each entry of tasks (NaN: not in use this tick).\n"
    "float64[] activation\n"
    "# Task-error norm of each entry of tasks (NaN: not in use this tick).\n"
    "float64[] task_error\n"
    "# Number of QPs solved this tick.\n"
    "uint32 n_qp\n"
    "# Wall-clock time of the controller step [s].\n"
    "float64 solve_time\n"
    "# 0 solved, 1 max_iter, 2 infeasible, 3 numerical (hqp_bench.qp.problem.HQPStatus).\n"
    "uint8 status\n"
    "# The controller fell back to its safe torque this tick.\n"
    "bool fallback\n"
    "# At least one drive saturated this tick.\n"
    "bool saturated\n"
    "# Realtime runs: no new torque reached the drives by this tick's deadline, so they held the\n"
    "# previous one (always false in the default, unpaced simulation).\n"
    "bool deadline_missed\n"
    "# Yoshikawa manipulability of the EE Jacobian (NaN without an EE task).\n"
    "float64 manipulability\n"
    "# Smallest arm-obstacle distance [m] (NaN when there are no obstacles).\n"
    "float64 min_obstacle_distance\n"
    "# Torque after the drives' saturation [N m], joint order of /joint_states.\n"
    "float64[] effort_applied\n"
)

EVENT_MSG = (
    "# A controller event: transition_start, transition_end, task_inserted, task_removed,\n"
    "# fallback, recovered, saturation.\n"
    "std_msgs/Header header\n"
    "string kind\n"
    "string detail\n"
)

POSE_STAMPED_MSG = (
    "# A pose with reference coordinate frame and timestamp.\n"
    "std_msgs/Header header\n"
    "Pose pose\n"
)
_POSE_DEPS = (
    f"{_SEP}MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    f"{_SEP}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    f"{_SEP}MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
)

#: schema name -> full ros2msg text (main definition, then its dependencies, ROS 2 style)
SCHEMAS: dict[str, str] = {
    "sensor_msgs/msg/JointState": JOINT_STATE_MSG + _HEADER_DEPS,
    "hqp_bench_msgs/msg/ControllerStatus": CONTROLLER_STATUS_MSG + _HEADER_DEPS,
    "hqp_bench_msgs/msg/Event": EVENT_MSG + _HEADER_DEPS,
    "geometry_msgs/msg/PoseStamped": POSE_STAMPED_MSG + _HEADER_DEPS + _POSE_DEPS,
}

CHANNELS = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_STATUS: "hqp_bench_msgs/msg/ControllerStatus",
    TOPIC_EE_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_EE_TARGET: "geometry_msgs/msg/PoseStamped",
    TOPIC_EVENTS: "hqp_bench_msgs/msg/Event",
}


# --------------------------------------------------------------------------- CDR layouts
class Layout:
    """A fixed little-endian CDR layout: template bytes and the offsets of numeric slots.

    Built field by field like a CDR writer (alignment relative to the byte after the 4-byte
    encapsulation header); numeric fields that change from message to message are named
    *slots*, so a batch of messages is a ``(n, size)`` uint8 array filled column-wise.
    """

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation
        self.slots: dict[str, tuple[int, np.dtype, int, bool]] = {}  # offset, dtype, count, seq

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        self.buf += b"\x00" * pad

    def _prim(self, fmt: str, size: int, value: Any, slot: str | None, dtype: str) -> None:
        self._align(size)
        if slot is not None:
            self.slots[slot] = (len(self.buf), np.dtype(dtype), 1, False)
        self.buf += struct.pack("<" + fmt, value)

    def u8(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("B", 1, value, slot, "u1")

    def u32(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("I", 4, value, slot, "<u4")

    def i32(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("i", 4, value, slot, "<i4")

    def f64(self, value: float = 0.0, slot: str | None = None) -> None:
        self._prim("d", 8, value, slot, "<f8")

    def string(self, s: str) -> None:
        data = s.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\x00"

    def strings(self, items: Sequence[str]) -> None:
        self.u32(len(items))
        for s in items:
            self.string(s)

    def f64_seq(self, count: int, slot: str) -> None:
        self.u32(count)
        if count:
            self._align(8)
        self.slots[slot] = (len(self.buf), np.dtype("<f8"), count, True)
        self.buf += b"\x00" * (8 * count)

    def header(self, frame_id: str = FRAME_ID) -> None:
        self.i32(0, "sec")
        self.u32(0, "nanosec")
        self.string(frame_id)

    @property
    def size(self) -> int:
        return len(self.buf)

    # -- batch encode / decode
    def fill(self, n: int, values: dict[str, np.ndarray]) -> np.ndarray:
        """``n`` messages as an ``(n, size)`` uint8 array; ``values[slot]``: (n,) or (n, count)."""
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = np.frombuffer(bytes(self.buf), dtype=np.uint8)
        for name, (off, dt, count, _) in self.slots.items():
            if count == 0:
                continue
            v = np.ascontiguousarray(np.asarray(values[name]).reshape(n, count), dtype=dt)
            out[:, off:off + dt.itemsize * count] = v.view(np.uint8).reshape(n, -1)
        return out

    def extract(self, rows: np.ndarray, name: str) -> np.ndarray:
        """Slot ``name`` of an ``(n, size)`` uint8 array: (n,) or (n, count)."""
        off, dt, count, seq = self.slots[name]
        raw = np.ascontiguousarray(rows[:, off:off + dt.itemsize * count])
        vals = raw.view(dt).reshape(len(rows), count).astype(dt.newbyteorder("="))
        return vals if seq else vals[:, 0]


def joint_state_layout(names: Sequence[str]) -> Layout:
    lay = Layout()
    lay.header()
    lay.strings(list(names))
    n = len(names)
    lay.f64_seq(n, "position")
    lay.f64_seq(n, "velocity")
    lay.f64_seq(n, "effort")
    return lay


def status_layout(tasks: Sequence[str], stack_size: int, n_joints: int,
                   frame_id: str = FRAME_ID) -> Layout:
    lay = Layout()
    lay.header(frame_id)
    lay.strings(list(tasks))
    lay.u32(stack_size)
    lay.f64_seq(len(tasks), "activation")
    lay.f64_seq(len(tasks), "task_error")
    lay.u32(0, "n_qp")
    lay.f64(0.0, "solve_time")
    lay.u8(0, "status")
    lay.u8(0, "fallback")
    lay.u8(0, "saturated")
    lay.u8(0, "deadline_missed")  # in the padding before the next float64: same size as before
    lay.f64(0.0, "manipulability")
    lay.f64(0.0, "min_obstacle_distance")
    lay.f64_seq(n_joints, "effort_applied")
    return lay


def pose_layout(frame_id: str = FRAME_ID) -> Layout:
    lay = Layout()
    lay.header(frame_id)
    for name in ("px", "py", "pz", "qx", "qy", "qz", "qw"):
        lay.f64(0.0, name)
    return lay


def encode_event(sec: int, nanosec: int, kind: str, detail: str) -> bytes:
    lay = Layout()
    lay.i32(sec)
    lay.u32(nanosec)
    lay.string(FRAME_ID)
    lay.string(kind)
    lay.string(detail)
    return bytes(lay.buf)
