"""The MCAP layout of a recording: the ROS 2 message definitions and their fixed CDR layouts.

One ``ros2msg`` schema per message type (:data:`SCHEMAS`), one channel per topic
(:data:`CHANNELS`); :class:`Layout` packs and unpacks a batch of messages of one fixed layout
as an ``(n, size)`` byte array. Used by the encoder (:mod:`hqp_bench.io.encoder`) and the
loader (:mod:`hqp_bench.io.loader`).
"""

from __future__ import annotations

import struct
import textwrap
from collections.abc import Mapping
from typing import Any, Iterator, Sequence

import numpy as np

from hqp_bench.signals.registry import (TOPIC_EE_POSE, TOPIC_EE_TARGET, TOPIC_EVENTS,
                                        TOPIC_JOINT_STATES, TOPIC_STATUS, Signal, signals_in)

__all__ = ["SCHEMAS", "schemas", "STATUS_SCHEMA", "CHANNELS", "FRAME_ID", "Layout",
           "joint_state_layout", "status_layout", "status_fields", "pose_layout", "encode_event", "TOPIC_JOINT_STATES", "TOPIC_STATUS", "TOPIC_EVENTS",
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

STACK_FIELD = "tasks"  # the status field the stack signal is recorded as (with stack_size)
_STATUS_INTRO = (
    "# Per-tick diagnostics of the hqp_bench hierarchical-QP inverse-dynamics controller.\n"
    "# header.stamp: simulated time since the start of the run.\n"
    "std_msgs/Header header\n"
)
_STACK_FIELDS = (
    "# Tasks of this tick: the structural stack (highest priority first), then the tasks in use\n"
    "# outside it during a transition (being inserted or removed), in task-declaration order.\n"
    "string[] tasks\n"
    "# The first stack_size entries of tasks are the structural stack.\n"
    "uint32 stack_size\n"
)


def _comment(sig: Signal) -> str:
    text = sig.doc.rstrip(".") + (f" [{sig.unit}]." if sig.unit else ".")
    return "".join(f"# {line}\n" for line in textwrap.wrap(text, 92))


def controller_status_msg() -> str:
    """The ControllerStatus definition: one field per signal recorded in /hqp/status, in
    registry order, each under its doc."""
    out = _STATUS_INTRO
    for sig in signals_in(TOPIC_STATUS):
        if sig.message_field == STACK_FIELD:
            out += _STACK_FIELDS
        else:
            out += _comment(sig) + f"{sig.ros_type} {sig.message_field}\n"
    return out


EVENT_MSG = (
    "# A controller event: transition_start, transition_end, task_inserted, task_removed,\n"
    "# fallback, recovered, saturation; or a drives' event: reflex (detail: '<kind> <joint>:\n"
    "# value <v> <unit> > limit <l> <unit>'), powered_off.\n"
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

def schemas() -> dict[str, str]:
    """Schema name -> full ros2msg text (main definition, then its dependencies, ROS 2 style),
    of the signals registered now."""
    return {
        "sensor_msgs/msg/JointState": JOINT_STATE_MSG + _HEADER_DEPS,
        STATUS_SCHEMA: controller_status_msg() + _HEADER_DEPS,
        "hqp_bench_msgs/msg/Event": EVENT_MSG + _HEADER_DEPS,
        "geometry_msgs/msg/PoseStamped": POSE_STAMPED_MSG + _HEADER_DEPS + _POSE_DEPS,
    }


class _Schemas(Mapping):
    """:func:`schemas` as a mapping, read when used (a signal registered later is in it)."""

    def __getitem__(self, name: str) -> str:
        return schemas()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(schemas())

    def __len__(self) -> int:
        return len(schemas())


#: schema name -> full ros2msg text, as of the registry now
SCHEMAS: Mapping[str, str] = _Schemas()
STATUS_SCHEMA = "hqp_bench_msgs/msg/ControllerStatus"

CHANNELS = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_STATUS: STATUS_SCHEMA,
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
    """JointState: header, names, then one float64[] per signal recorded in /joint_states
    (position, velocity, effort: ROS's fields, which the registry's entries name)."""
    lay = Layout()
    lay.header()
    lay.strings(list(names))
    for sig in signals_in(TOPIC_JOINT_STATES):
        lay.f64_seq(len(names), sig.message_field)
    return lay


def status_fields(text: str | None = None) -> list[tuple[str, str]]:
    """(ROS type, name) of the ControllerStatus fields after its header: of ``text`` (a
    recording's own schema, which may be older or newer than this code), else of the
    registry now."""
    if text is None:
        text = controller_status_msg()
    main = text.split("=" * 80, 1)[0]
    out = []
    for line in main.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            kind, name = line.split()[:2]
            if name != "header":
                out.append((kind, name))
    return out


_SCALARS = {"bool": "u8", "uint8": "u8", "uint32": "u32", "int32": "i32", "float64": "f64"}


def status_layout(tasks: Sequence[str], stack_size: int, n_joints: int,
                  frame_id: str = FRAME_ID, fields: Sequence[tuple[str, str]] | None = None,
                  ) -> Layout:
    """The ControllerStatus layout of one tick's tasks: ``fields`` (default: the registry's,
    :func:`status_fields`) in order, each a slot named by its field. A float64[] has one value
    per task (a "T" signal), per joint ("n") or its signal's length. Raises ValueError for a
    field it cannot lay out (a sequence of a signal not registered here)."""
    by_field = {sig.message_field: sig for sig in signals_in(TOPIC_STATUS)}
    lay = Layout()
    lay.header(frame_id)
    for kind, name in status_fields() if fields is None else fields:
        if name == STACK_FIELD:
            lay.strings(list(tasks))
        elif name == "stack_size":
            lay.u32(stack_size)
        elif kind in _SCALARS:
            getattr(lay, _SCALARS[kind])(0, name)
        elif kind == "float64[]" and name in by_field:
            shape = by_field[name].shape
            lay.f64_seq(len(tasks) if shape == "T" else n_joints if shape == "n" else int(shape),
                        name)
        else:
            raise ValueError(f"ControllerStatus field {kind} {name}: no registered signal "
                             "records it, so its length is unknown")
    return lay


POSE_TOPICS = (TOPIC_EE_POSE, TOPIC_EE_TARGET)  # geometry_msgs/msg/PoseStamped
# A pose signal's slots in the message, and which of its columns fill them: a position is
# x, y, z; an orientation is w, x, y, z in the trace and x, y, z, w in ROS.
POSE_SLOTS = {"position": ("px", "py", "pz"), "orientation": ("qx", "qy", "qz", "qw")}
POSE_ORDER = {"position": [0, 1, 2], "orientation": [1, 2, 3, 0]}


def pose_layout(frame_id: str = FRAME_ID) -> Layout:
    lay = Layout()
    lay.header(frame_id)
    for name in (*POSE_SLOTS["position"], *POSE_SLOTS["orientation"]):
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
