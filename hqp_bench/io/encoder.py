"""Encoding a trace's rows as the recording's CDR messages, a batch at a time (vectorised over
the ticks of a batch, not message by message). :class:`TickEncoder` keeps the layouts of one
recording; :class:`~hqp_bench.io.record.McapRecorder` writes what it yields."""

from __future__ import annotations

from typing import Iterator

import numpy as np

from hqp_bench.io.schema import (POSE_ORDER, POSE_SLOTS, POSE_TOPICS, STACK_FIELD,
                                 TOPIC_JOINT_STATES, TOPIC_STATUS, Layout, joint_state_layout,
                                 pose_layout, status_layout)
from hqp_bench.signals.registry import signals_in
from hqp_bench.signals.trace import Trace

IDENTITY = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z: the orientation of a pose without one

__all__ = ["TickEncoder", "stamps"]


def stamps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seconds -> (ns int64, sec int32, nanosec uint32); negative or NaN times are an error."""
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)) or (t.size and t.min() < 0):
        raise ValueError("tick times must be finite and >= 0 to be recorded")
    ns = np.round(t * 1e9).astype(np.int64)
    return ns, (ns // 1_000_000_000).astype(np.int32), (ns % 1_000_000_000).astype(np.uint32)


class TickEncoder:
    """The messages of one recording's ticks; its joint and task names are fixed by the first
    batch (a later batch with other names is a ValueError)."""

    def __init__(self) -> None:
        self._layout_key: tuple | None = None
        self._js_layout: Layout | None = None
        self.pose_layout = pose_layout()
        self.status_layouts: dict[tuple, Layout] = {}

    def messages(self, tr: Trace, a: int, b: int) -> Iterator[tuple[str, int, int, bytes]]:
        """Rows ``[a, b)`` of ``tr`` as (topic, stamp ns, sequence, CDR bytes), tick by tick:
        every tick's /joint_states and /hqp/status, a pose topic's only on the ticks where its
        signals (those not ``optional``) are finite."""
        n = b - a
        sl = slice(a, b)
        ns, sec, nsec = stamps(tr.t[sl])
        key = (tuple(tr.joint_names), tuple(tr.task_names))
        if self._layout_key is None:
            self._layout_key = key
            self._js_layout = joint_state_layout(tr.joint_names)
        elif key != self._layout_key:
            raise ValueError("joint or task names changed between batches of one recording")
        stamp = {"sec": sec, "nanosec": nsec}
        js_lay = self._js_layout
        js = js_lay.fill(n, {**stamp, **{sig.message_field: getattr(tr, sig.name)[sl]
                                         for sig in signals_in(TOPIC_JOINT_STATES)}}).tobytes()
        status = self._encode_status(tr, a, b, len(tr.joint_names), stamp)
        poses = [(topic, *self._encode_pose(tr, topic, sl, stamp)) for topic in POSE_TOPICS]
        ns_l = ns.tolist()
        js_size, ps = js_lay.size, self.pose_layout.size
        for j in range(n):
            t_ns = ns_l[j]
            seq = a + j
            yield TOPIC_JOINT_STATES, t_ns, seq, js[j * js_size:(j + 1) * js_size]
            yield TOPIC_STATUS, t_ns, seq, status[j]
            for topic, blob, ok in poses:
                if ok[j]:
                    yield topic, t_ns, seq, blob[j * ps:(j + 1) * ps]

    def _encode_pose(self, tr: Trace, topic: str, sl: slice,
                     stamp: dict[str, np.ndarray]) -> tuple[bytes, list[bool]]:
        """A pose topic's messages of rows ``sl`` and which ticks have one. An ``optional``
        orientation that is not finite (no target orientation held) is the identity."""
        n = len(stamp["sec"])
        values = dict(stamp)
        ok = np.ones(n, bool)
        for sig in signals_in(topic):
            arr = getattr(tr, sig.name, None)
            v = np.full((n, sig.shape), np.nan) if arr is None else arr[sl]
            finite = np.isfinite(v).all(1)
            if sig.optional:
                v = v.copy()
                v[~finite] = IDENTITY if sig.message_field == "orientation" else 0.0
            else:
                ok &= finite
            values.update(zip(POSE_SLOTS[sig.message_field], v[:, POSE_ORDER[sig.message_field]].T))
        return self.pose_layout.fill(n, values).tobytes(), ok.tolist()

    def _encode_status(self, tr: Trace, a: int, b: int, nj: int,
                       stamp: dict[str, np.ndarray]) -> list[bytes]:
        """The /hqp/status message of each row: one layout per (stack, tasks in use outside
        it); a task signal ("T") lists the values of those tasks."""
        n = b - a
        T = len(tr.task_names)
        sigs = [sig for sig in signals_in(TOPIC_STATUS) if sig.message_field != STACK_FIELD]
        per_task = [getattr(tr, sig.name)[a:b] for sig in sigs if sig.shape == "T"]
        sid = np.asarray(tr.stack_id[a:b], dtype=np.int64)
        index = {name: k for k, name in enumerate(tr.task_names)}
        # Layout key per tick: (stack id, bitmask of tasks in use outside the stack); a task
        # is in use on a tick where any task signal has a value for it.
        in_use = np.zeros((n, T), bool)
        for arr in per_task:
            in_use |= ~np.isnan(arr)
        stack_cols = {s: [index[name] for name in tr.stacks[s] if name in index]
                      for s in np.unique(sid).tolist()}
        extra = in_use.copy()
        for s, cols in stack_cols.items():
            rows = sid == s
            if cols:
                extra[np.ix_(rows, cols)] = False
        if T > 62:
            raise ValueError("more than 62 tasks are not supported by the recorder")
        bits = (extra.astype(np.int64) << np.arange(T, dtype=np.int64)).sum(1) if T else \
            np.zeros(n, np.int64)
        combos, inverse = np.unique(np.stack([sid, bits], axis=1), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        out: list[bytes] = [b""] * n
        for g_idx, (s, mask) in enumerate(combos.tolist()):
            rows = np.flatnonzero(inverse == g_idx)
            stack = [str(x) for x in tr.stacks[s]]
            extras = [tr.task_names[k] for k in range(T) if mask >> k & 1]
            tasks = stack + extras
            lkey = (tuple(tasks), len(stack), nj)
            lay = self.status_layouts.get(lkey)
            if lay is None:
                lay = self.status_layouts[lkey] = status_layout(tasks, len(stack), nj)
            cols = [index.get(name, -1) for name in tasks]
            nan_col = np.full((len(rows), 1), np.nan)

            def pick(arr: np.ndarray) -> np.ndarray:
                sub = arr[rows]
                if not cols:
                    return np.zeros((len(rows), 0))
                return np.hstack([sub[:, [c]] if c >= 0 else nan_col for c in cols])

            values = {"sec": stamp["sec"][rows], "nanosec": stamp["nanosec"][rows]}
            for sig in sigs:
                arr = getattr(tr, sig.name)[a:b]
                values[sig.message_field] = pick(arr) if sig.shape == "T" else arr[rows]
            blob = lay.fill(len(rows), values).tobytes()
            size = lay.size
            for j, i in enumerate(rows.tolist()):
                out[i] = blob[j * size:(j + 1) * size]
        return out
