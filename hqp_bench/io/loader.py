"""Loading a recording back as a :class:`~hqp_bench.signals.trace.Trace` (see :func:`load`)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from hqp_bench.io.chunks import Raw, check_file, read_raw, schema_name, topic_messages
from hqp_bench.io.provenance import METADATA_NAME, RESERVED, RUN_METADATA_NAME, meta_from_record
from hqp_bench.io.schema import (POSE_ORDER, POSE_SLOTS, POSE_TOPICS, STACK_FIELD, STATUS_SCHEMA,
                                 TOPIC_EVENTS, TOPIC_JOINT_STATES, TOPIC_STATUS, Layout,
                                 joint_state_layout, pose_layout, status_fields, status_layout)
from hqp_bench.signals.registry import signals_in
from hqp_bench.signals.events import Event
from hqp_bench.signals.trace import Trace

__all__ = ["load"]

def read_string(data: bytes, pos: int) -> tuple[str, int]:
    pos += (-(pos - 4)) % 4
    (n,) = struct.unpack_from("<I", data, pos)
    pos += 4
    return data[pos:pos + n - 1].decode(), pos + n


def read_strings(data: bytes, pos: int) -> tuple[list[str], int]:
    pos += (-(pos - 4)) % 4
    (count,) = struct.unpack_from("<I", data, pos)
    pos += 4
    out = []
    for _ in range(count):
        s, pos = read_string(data, pos)
        out.append(s)
    return out, pos


def check_encapsulation(data: bytes, path: Path, topic: str) -> None:
    if data[:2] != b"\x00\x01":
        raise ValueError(f"{path}: {topic} messages are not little-endian CDR "
                         f"(encapsulation {data[:4]!r})")


def message_rows(datas: list[bytes], size: int, path: Path, topic: str) -> np.ndarray:
    if any(len(d) != size for d in datas):
        raise ValueError(f"{path}: {topic} messages do not all have the expected layout "
                         f"({size} bytes); not written by hqp_bench.io.record?")
    return np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), size)


def load(path: str | Path) -> Trace:
    """Read a run written by :func:`write_mcap` / :class:`McapRecorder` back as a :class:`Trace`.

    Every registered signal the file records is rebuilt (``q``, ``qd``, ``tau`` bit for bit;
    times to the nanosecond), plus ``stacks``/``stack_id``, ``events`` and ``meta``; a signal
    the file predates keeps its initial value (its /hqp/status fields are read by the file's
    own schema). The ticks are the ``/joint_states`` messages; other topics are matched to
    them by stamp. An unfinished file (no summary, e.g. the process was killed) is read front
    to back up to the last complete chunk and the trace's ``error`` says so.

    Raises FileNotFoundError for a missing file and ValueError for a file that is not an MCAP,
    has no ``/joint_states`` or does not have the layouts written here.
    """
    path = Path(path)
    check_file(path)
    raw = read_raw(path)
    datas, ns = topic_messages(raw, TOPIC_JOINT_STATES)
    if not datas:
        if raw.truncated:  # cut before its first complete tick: say that, not "not ours"
            raise ValueError(f"{path}: {raw.truncated.split(';')[0]}, before the first complete "
                             "tick: nothing to load")
        if schema_name(raw, TOPIC_JOINT_STATES) is not None:
            raise ValueError(f"{path}: recording has no ticks (no /joint_states messages)")
        raise ValueError(f"{path}: MCAP file has no /joint_states channel; not an hqp_bench "
                         "recording")
    if schema_name(raw, TOPIC_JOINT_STATES) != "sensor_msgs/msg/JointState":
        raise ValueError(f"{path}: /joint_states is not sensor_msgs/msg/JointState")
    check_encapsulation(datas[0], path, TOPIC_JOINT_STATES)
    names, _ = read_strings(datas[0], read_string(datas[0], 12)[1])

    rec = raw.metadata.get(METADATA_NAME, {})
    run = raw.metadata.get(RUN_METADATA_NAME, {})
    joint_names = json.loads(rec["joint_names"]) if "joint_names" in rec else names
    task_names: list[str] = json.loads(rec["task_names"]) if "task_names" in rec else []
    N = len(datas)
    if "dt" in rec:
        dt = float(rec["dt"])
    else:
        dt = float(np.median(np.diff(ns))) * 1e-9 if N > 1 else 0.0

    # status first, to learn task names that the metadata may lack
    status = _StatusGroups(raw, path, len(names))
    for name in status.task_names():
        if name not in task_names:
            task_names.append(name)
    tr = Trace(joint_names=list(joint_names), task_names=list(task_names), capacity=N, dt=dt)
    js_lay = joint_state_layout(names)
    rows = message_rows(datas, js_lay.size, path, TOPIC_JOINT_STATES)
    tr.t[:] = ns * 1e-9
    for sig in signals_in(TOPIC_JOINT_STATES):
        getattr(tr, sig.name)[:] = js_lay.extract(rows, sig.message_field)
    ticks = _TickIndex(ns)
    status.load_into(tr, ticks)
    for topic in POSE_TOPICS:
        _load_pose(raw, path, topic, tr, ticks)

    ev_datas, ev_ns = topic_messages(raw, TOPIC_EVENTS)
    events = []
    for d, t_ns in zip(ev_datas, ev_ns.tolist()):
        _, pos = read_string(d, 12)
        kind, pos = read_string(d, pos)
        detail, pos = read_string(d, pos)
        events.append(Event(t_ns * 1e-9, kind, detail))
    tr.events = events
    tr.n_ticks = N
    tr.meta = meta_from_record(rec)
    # provenance of the file (versions, git commit, command line, ...), apart from meta
    tr.provenance = {k: v for k, v in rec.items() if k in RESERVED and k != "meta_encoding"}
    tr.provenance["path"] = str(path)
    try:
        tr.interrupted = json.loads(run.get("interrupted", "false"))
    except json.JSONDecodeError:
        tr.interrupted = False
    tr.error = run.get("error", "")
    if raw.truncated:
        tr.error = (tr.error + "; " if tr.error else "") + raw.truncated
    elif not run:
        tr.error = (tr.error + "; " if tr.error else "") + "recording was not finished"
    return tr


class _TickIndex:
    """The tick of a message stamp: the /joint_states stamps are the ticks."""

    def __init__(self, ns: np.ndarray) -> None:
        self.ns = ns

    def __call__(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tick of each stamp, and which stamps match a tick exactly."""
        if not len(times):
            return np.zeros(0, np.int64), np.zeros(0, bool)
        idx = np.clip(np.searchsorted(self.ns, times), 0, len(self.ns) - 1)
        return idx, self.ns[idx] == times


def _file_status_fields(raw: Raw) -> list[tuple[str, str]] | None:
    """The ControllerStatus fields of the file's own schema (None: the file has none)."""
    for ch in raw.channels.values():
        sc = raw.schemas.get(ch.schema_id) if ch.topic == TOPIC_STATUS else None
        if sc is not None and sc.name == STATUS_SCHEMA:
            return status_fields(bytes(sc.data).decode("utf-8", "replace"))
    return None


class _StatusGroups:
    """A file's /hqp/status messages grouped by layout (the tick's tasks and stack)."""

    def __init__(self, raw: Raw, path: Path, nj: int) -> None:
        self.path = path
        self.datas, self.ns = topic_messages(raw, TOPIC_STATUS)
        fields = _file_status_fields(raw)
        self.groups: dict[bytes, list[int]] = {}
        self.layouts: dict[bytes, tuple[Layout, list[str], int]] = {}
        self.keys: list[bytes] = []
        prev_key, prev_end, prev_len = None, 0, -1
        for k, d in enumerate(self.datas):
            if prev_key is not None and len(d) == prev_len and d[12:prev_end] == prev_key:
                self.groups[prev_key].append(k)
                continue
            frame_id, pos = read_string(d, 12)
            tasks, pos = read_strings(d, pos)
            pos += (-(pos - 4)) % 4
            (stack_size,) = struct.unpack_from("<I", d, pos)
            pos += 4
            key = d[12:pos]
            if key not in self.layouts:
                try:
                    lay = status_layout(tasks, stack_size, nj, frame_id, fields)
                except ValueError as exc:
                    raise ValueError(f"{path}: {TOPIC_STATUS}: {exc}") from None
                self.layouts[key] = (lay, tasks, stack_size)
                self.groups[key] = []
                self.keys.append(key)
            if self.layouts[key][0].size != len(d):
                raise ValueError(f"{path}: {TOPIC_STATUS} message {k} has an unexpected layout")
            self.groups[key].append(k)
            prev_key, prev_end, prev_len = key, pos, len(d)

    def task_names(self) -> list[str]:
        out: list[str] = []
        for _, tasks, _ in self.layouts.values():
            out += [name for name in tasks if name not in out]
        return out

    def load_into(self, tr: Trace, tick_index: _TickIndex) -> None:
        """Every status signal of every group into its ticks; the stacks in order of first
        appearance (as Trace.record numbers them)."""
        tindex = {name: k for k, name in enumerate(tr.task_names)}
        st_tick, st_ok = tick_index(self.ns)
        first_tick = {key: int(st_tick[self.groups[key][0]]) for key in self.keys}
        stack_index: dict[tuple[str, ...], int] = {}
        stacks: list[tuple[str, ...]] = []
        for key in sorted(self.keys, key=lambda k_: first_tick[k_]):
            _, tasks, stack_size = self.layouts[key]
            stack = tuple(tasks[:stack_size])
            if stack not in stack_index:
                stack_index[stack] = len(stacks)
                stacks.append(stack)
        sigs = [sig for sig in signals_in(TOPIC_STATUS) if sig.message_field != STACK_FIELD]
        for key in self.keys:
            lay, tasks, stack_size = self.layouts[key]
            members = np.asarray(self.groups[key])
            members = members[st_ok[members]]
            if not len(members):
                continue
            ticks = st_tick[members]
            r = message_rows([self.datas[m] for m in members.tolist()], lay.size, self.path,
                             TOPIC_STATUS)
            cols = [tindex[name] for name in tasks]
            for sig in sigs:
                if sig.message_field not in lay.slots:  # the file predates the signal
                    continue
                arr = getattr(tr, sig.name)
                vals = lay.extract(r, sig.message_field)
                if sig.dtype == "?":
                    vals = vals != 0
                if sig.shape == "T":
                    if cols:
                        arr[np.ix_(ticks, cols)] = vals
                else:
                    arr[ticks] = vals.astype(arr.dtype, copy=False)
            tr.stack_id[ticks] = stack_index[tuple(tasks[:stack_size])]
        tr.stacks = stacks
        tr._stack_index = dict(stack_index)


def _load_pose(raw: Raw, path: Path, topic: str, tr: Trace, tick_index: _TickIndex) -> None:
    """The signals of a pose topic on the ticks that have a message."""
    p_datas, p_ns = topic_messages(raw, topic)
    if not p_datas:
        return
    pl = pose_layout()
    idx, ok = tick_index(p_ns)
    r = message_rows(p_datas, pl.size, path, topic)[ok]
    idx = idx[ok]
    for sig in signals_in(topic):
        field = sig.message_field
        cols = np.stack([pl.extract(r, k) for k in POSE_SLOTS[field]], axis=1)
        out = np.empty_like(cols)
        out[:, POSE_ORDER[field]] = cols
        getattr(tr, sig.name)[idx] = out
