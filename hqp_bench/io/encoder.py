"""Encoding a trace's rows as the recording's CDR messages, a batch at a time (vectorised over
the ticks of a batch, not message by message). :class:`TickEncoder` keeps the layouts of one
recording; :class:`~hqp_bench.io.record.McapRecorder` writes what it yields."""

from __future__ import annotations

from typing import Iterator

import numpy as np

from hqp_bench.io.schema import (TOPIC_EE_POSE, TOPIC_EE_TARGET, TOPIC_JOINT_STATES, TOPIC_STATUS,
                                 Layout, joint_state_layout, pose_layout, status_layout)
from hqp_bench.signals.trace import Trace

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
        """Rows ``[a, b)`` of ``tr`` as (topic, stamp ns, sequence, CDR bytes), tick by tick."""
        n = b - a
        sl = slice(a, b)
        ns, sec, nsec = stamps(tr.t[sl])
        key = (tuple(tr.joint_names), tuple(tr.task_names))
        if self._layout_key is None:
            self._layout_key = key
            self._js_layout = joint_state_layout(tr.joint_names)
        elif key != self._layout_key:
            raise ValueError("joint or task names changed between batches of one recording")
        nj = len(tr.joint_names)
        stamp = {"sec": sec, "nanosec": nsec}

        js = self._js_layout.fill(n, {**stamp, "position": tr.q[sl], "velocity": tr.qd[sl],
                                      "effort": tr.tau[sl]}).tobytes()
        js_size = self._js_layout.size

        status = self._encode_status(tr, a, b, nj, stamp)

        pl = self.pose_layout
        pos, quat = tr.ee_pos[sl], tr.ee_quat[sl]
        pose_ok = np.isfinite(pos).all(1) & np.isfinite(quat).all(1)
        pose = pl.fill(n, {**stamp, "px": pos[:, 0], "py": pos[:, 1], "pz": pos[:, 2],
                           "qx": quat[:, 1], "qy": quat[:, 2], "qz": quat[:, 3],
                           "qw": quat[:, 0]}).tobytes()
        tgt = tr.ee_target[sl]
        tgt_ok = np.isfinite(tgt).all(1)
        # The target's orientation (the EE task's held R_ref); the identity where the trace
        # has none (a hand-made trace, a recording from before the field existed).
        tq = getattr(tr, "ee_target_quat", None)
        tq = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if tq is None else tq[sl].copy()
        tq[~np.isfinite(tq).all(1)] = [1.0, 0.0, 0.0, 0.0]
        target = pl.fill(n, {**stamp, "px": tgt[:, 0], "py": tgt[:, 1], "pz": tgt[:, 2],
                             "qx": tq[:, 1], "qy": tq[:, 2], "qz": tq[:, 3],
                             "qw": tq[:, 0]}).tobytes()
        ps = pl.size

        ns_l = ns.tolist()
        pose_l, tgt_l = pose_ok.tolist(), tgt_ok.tolist()
        for j in range(n):
            t_ns = ns_l[j]
            seq = a + j
            yield TOPIC_JOINT_STATES, t_ns, seq, js[j * js_size:(j + 1) * js_size]
            yield TOPIC_STATUS, t_ns, seq, status[j]
            if pose_l[j]:
                yield TOPIC_EE_POSE, t_ns, seq, pose[j * ps:(j + 1) * ps]
            if tgt_l[j]:
                yield TOPIC_EE_TARGET, t_ns, seq, target[j * ps:(j + 1) * ps]

    def _encode_status(self, tr: Trace, a: int, b: int, nj: int,
                       stamp: dict[str, np.ndarray]) -> list[bytes]:
        n = b - a
        T = len(tr.task_names)
        beta, err = tr.beta[a:b], tr.task_error[a:b]
        sid = np.asarray(tr.stack_id[a:b], dtype=np.int64)
        index = {name: k for k, name in enumerate(tr.task_names)}
        # Layout key per tick: (stack id, bitmask of tasks in use outside the stack).
        in_use = ~(np.isnan(beta) & np.isnan(err)) if T else np.zeros((n, 0), bool)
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

            g = lambda arr: np.asarray(arr[a:b])[rows]  # noqa: E731
            blob = lay.fill(len(rows), {
                "sec": stamp["sec"][rows], "nanosec": stamp["nanosec"][rows],
                "activation": pick(beta), "task_error": pick(err),
                "n_qp": g(tr.n_qp).astype(np.uint32),
                "solve_time": g(tr.solve_time),
                "status": g(tr.status).astype(np.uint8),
                "fallback": g(tr.fallback).astype(np.uint8),
                "saturated": g(tr.saturated).astype(np.uint8),
                "deadline_missed": g(tr.deadline_missed).astype(np.uint8),
                "manipulability": g(tr.manipulability),
                "min_obstacle_distance": g(tr.min_obstacle_distance),
                "effort_applied": g(tr.tau_applied),
            }).tobytes()
            size = lay.size
            for j, i in enumerate(rows.tolist()):
                out[i] = blob[j * size:(j + 1) * size]
        return out
