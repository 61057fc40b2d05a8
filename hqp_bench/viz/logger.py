"""Logging one run into a Rerun recording (:class:`RunLogger`): the whole of a finished run
(``hqp-bench view``) or batch by batch while it runs (the live stream, :mod:`hqp_bench.viz.live`).
Per-tick series go in bulk with ``rr.send_columns`` on the ``sim_time`` timeline (a duration, s).

Entity paths, per run ``runs/<label>/``::

    continuity/max_abs_dtau    max_i |τ_i(k) - τ_i(k-1)| per tick [N m] (the worst step)
    continuity/torque_rate     the same over dt [N m/s]; .../torque_rate_limit: the drives'
                               limit (meta["drives"]; the Panda's 1,000 N m/s without one)
    continuity/<event kind>    ▶ ◀ ▲ ▼ markers at transition starts/ends, task insertions/removals,
                               ✕ at a drive reflex (the arm powered off)
    torque/joint<i>            commanded τ_i [N m]
    torque_change/joint<i>     per-tick Δτ_i [N m]
    activation/<task>          β of each task (only while the task is in use)
    task_error/<task>          task-error norm
    in_transition              1 while a stack transition runs, else 0
    joints/q<i>                q_i [rad], with joints/q<i>/hard_min|hard_max (model limits) and
                               joints/q<i>/soft_min|soft_max (from meta or the scenario YAML)
    <diagnostic>               each registered signal with a plot (controller_time [ms],
                               manipulability, obstacle_distance), and ee_error
    events                     TextLog of the controller events at their times
    arm/<body>                 Transform3D of each arm body (forward kinematics of q, ~60 Hz),
    arm/<body>/geoms           its collision geoms (solid for the first run, ghosts after)
    obstacles/<name>           model geoms that are not part of the arm, and the obstacles of
                               meta["obstacles"] or of the scenario YAML in meta["scenario"]
    ee_path, ee_target_path    LineStrips3D of the EE and target paths
    ee_target, ee_frame        the EE target and the EE pose as frames (recorded orientation)
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hqp_bench.signals.trace import Trace
from hqp_bench.viz.arm import ArmGeometry, resolve_model
from hqp_bench.viz.blueprint import (CONTROLLER_BUDGET_MS, PANDA_TORQUE_RATE_LIMIT, RATE_AXIS_MAX,
                                     TIMELINE, VIEW_HZ, RunInfo, diagnostic_values,
                                     diagnostic_views, entity_label)
from hqp_bench.viz.meta import meta_obstacles, soft_limits, torque_rate_limit

__all__ = ["RunLogger", "transition_flag", "event_text"]


def transition_flag(t: np.ndarray, events: Sequence[Any]) -> np.ndarray:
    """1 at the times of ``t`` inside a stack transition (transition_start .. transition_end
    of ``events``; a transition without its end yet runs to the end of ``t``), else 0."""
    flag = np.zeros(len(t))
    start = None
    for ev in events:
        if ev.kind == "transition_start":
            start = ev.t if start is None else start
        elif ev.kind == "transition_end" and start is not None:
            flag[(t >= start - 1e-12) & (t < ev.t - 1e-12)] = 1.0
            start = None
    if start is not None:
        flag[t >= start - 1e-12] = 1.0
    return flag


def event_text(ev: Any, label: str = "") -> str:
    """An events-table row: its time first (Rerun's time column is cut to a few characters),
    the run's label (the one table holds every run's events; the entity column is cut too),
    then kind and detail. An abrupt transition says it switched at once (its detail names the
    duration the scenario gave, which an abrupt switch does not use)."""
    detail = re.sub(r"\[abrupt, ([^\]]*?) s\]", r"[abrupt: at once, not over the \1 s given]",
                    str(ev.detail or ""))
    return (f"{float(ev.t):8.3f} s  " + (f"{label}  " if label else "") + str(ev.kind)
            + (f": {detail}" if detail else ""))


def _block_peaks(idx: np.ndarray, values: np.ndarray, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``idx`` (ascending tick indexes) of ``values`` (n, k) reduced to one row per block
    of ``every`` ticks (blocks aligned at tick multiples of ``every``): per column the value
    of largest magnitude in the block, at the block's first tick. Spikes survive decimation."""
    if every <= 1 or len(idx) == 0:
        return idx, values
    blk = idx // every
    starts = np.flatnonzero(np.r_[True, blk[1:] != blk[:-1]])
    hi = np.maximum.reduceat(values, starts, axis=0)
    lo = np.minimum.reduceat(values, starts, axis=0)
    return idx[starts], np.where(hi >= -lo, hi, lo)


class RunLogger:
    """Logs one run into a Rerun recording: static parts once (:meth:`start`), per-tick rows
    batch by batch (:meth:`rows`), events as they come (:meth:`events`), paths at the end
    (:meth:`finish`).

    ``hqp-bench view`` logs a finished run in one batch with every plot row
    (``plot_every=1``) and the arm at :data:`VIEW_HZ`; the live stream (:mod:`hqp_bench.viz.live`)
    logs each batch of a running trace with every ``plot_every``-th row (the continuity series
    and Δτ keep each block's largest value, so no torque step is lost) and every
    ``arm_every``-th arm pose. Rows must come in order, each batch after the previous one.
    """

    def __init__(self, rec, info: RunInfo, *, model_path: str | Path | None = None,
                 plot_every: int = 1, arm_every: int | None = None,
                 marker_level: float | None = None) -> None:
        import rerun as rr

        self.rr, self.rec, self.info = rr, rec, info
        self.base = info.base
        self.model_path = model_path
        self.plot_every = max(1, int(plot_every))
        self.arm_every = arm_every
        self.marker_level = marker_level  # height of the ▶/◀ markers in the |Δτ| plot
        self.entities: list[str] = []
        self.warnings: list[str] = []
        self._styled: set[str] = set()
        self._events_done = 0
        self._peak = 0.0  # largest |Δτ| so far (marker height while live)
        self._geom: ArmGeometry | None = None
        self._qidx: np.ndarray | None = None
        self._limits: list[tuple[str, float, str, list[int]]] = []
        self._arm_done = -1  # last tick whose arm pose was logged

    # ---------------------------------------------------------------- helpers
    @property
    def color(self) -> list[int]:
        return [*self.info.rgb, 255]

    def _series(self, path: str, t: np.ndarray, values: np.ndarray, name: str,
                color: list[int], width: float = 1.5, policy: str | None = None) -> None:
        """A scalar series (NaN rows left out); its style is logged with its first value."""
        rr = self.rr
        values = np.asarray(values, dtype=float)
        ok = np.isfinite(values)
        if not ok.any():
            return
        if not ok.all():
            t, values = t[ok], values[ok]
        if path not in self._styled:
            if self.info.index == 0 and color == self.color:
                width *= 2  # the first run's lines stay visible under the runs drawn over them
            kw = {} if policy is None else {"aggregation_policy": policy}
            rr.log(path, rr.SeriesLines(names=name, colors=[color], widths=width, **kw),
                   static=True, recording=self.rec)
            self._styled.add(path)
            self.entities.append(path)
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=values), recording=self.rec)

    def _points(self, path: str, t: np.ndarray, values: np.ndarray, name: str,
                marker: str) -> None:
        rr = self.rr
        if len(t) == 0:
            return
        if path not in self._styled:
            rr.log(path, rr.SeriesPoints(names=name, colors=[self.color], markers=marker,
                                         marker_sizes=6.0), static=True, recording=self.rec)
            self._styled.add(path)
            self.entities.append(path)
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=values), recording=self.rec)

    # ---------------------------------------------------------------- static parts
    def start(self, tr: Trace, meta: dict | None = None) -> None:
        """Model geometry, obstacles, joint limits and frames: everything not per tick.
        ``meta``: the run's meta (scenario, model, soft limits), default ``tr.meta``."""
        rr, rec, base, label = self.rr, self.rec, self.base, self.info.label
        meta = tr.meta if meta is None else meta
        nj = tr.q.shape[1]
        jnames = list(tr.joint_names) if len(tr.joint_names) == nj else [
            f"joint{i + 1}" for i in range(nj)]
        mpath = resolve_model(meta, self.model_path)
        try:
            self._geom = ArmGeometry(mpath)
        except (FileNotFoundError, ValueError) as exc:
            self.warnings.append(f"run {label!r}: no 3D view and no model limits ({exc})")
        grey, amber = [150, 150, 150, 255], [230, 160, 20, 255]
        if self._geom is not None:
            g = self._geom
            self._qidx = g.qpos_index(tr.joint_names)
            if self._qidx is None:
                self.warnings.append(f"run {label!r}: joints {tr.joint_names} do not match the "
                                     f"model {mpath}; no 3D arm")
            else:
                m = g.model
                jid = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
                for i, a in enumerate(self._qidx):
                    j = jid.get(int(a))
                    if j is not None and m.jnt_limited[j]:
                        qp = f"{base}/joints/q{i + 1}"
                        self._limits += [(f"{qp}/hard_min", float(m.jnt_range[j, 0]), "hard limit", grey),
                                         (f"{qp}/hard_max", float(m.jnt_range[j, 1]), "hard limit", grey)]
                ghost = self.info.is_ghost
                arm_color = [*self.info.rgb, 90 if ghost else 230]
                fill = "densewireframe" if ghost else "solid"
                for b in g.arm_bodies:
                    bp = f"{base}/arm/{entity_label(g.body_names[b])}"
                    gs = [k for k in g.arm_geoms if int(g.model.geom_bodyid[k]) == b]
                    for kind, arch in g.geom_archetypes(gs, world=False, color=arm_color,
                                                        fill=fill):
                        rr.log(f"{bp}/geoms/{kind}", arch, static=True, recording=rec)
                for k in g.obstacle_geoms:
                    name = g._mj.mj_id2name(g.model, g._mj.mjtObj.mjOBJ_GEOM, k) or f"geom{k}"
                    for _, arch in g.geom_archetypes([k], world=True, color=[200, 60, 60, 160]):
                        ep = f"{base}/obstacles/{entity_label(name)}"
                        rr.log(ep, arch, static=True, recording=rec)
                        self.entities.append(ep)
        soft = soft_limits(meta, jnames)
        if soft is not None:
            for i in range(nj):
                if np.isfinite(soft[0][i]):
                    qp = f"{base}/joints/q{i + 1}"
                    self._limits += [(f"{qp}/soft_min", float(soft[0][i]), "soft limit", amber),
                                     (f"{qp}/soft_max", float(soft[1][i]), "soft limit", amber)]
        rate_limit = torque_rate_limit(meta)
        if rate_limit is not None:
            self._limits.append((f"{base}/continuity/torque_rate_limit", rate_limit,
                                 "drives' torque-rate limit [N m/s]", grey))
        self._limits.append((f"{base}/controller_time_budget", CONTROLLER_BUDGET_MS,
                             "controller budget [ms]", grey))
        drawn = {e.rsplit("/", 1)[-1] for e in self.entities if e.startswith(f"{base}/obstacles/")}
        for name, arch in meta_obstacles(meta, [200, 60, 60, 160], skip=drawn):
            rr.log(f"{base}/obstacles/{name}", arch, static=True, recording=rec)
            self.entities.append(f"{base}/obstacles/{name}")
        green = [40, 200, 40, 255]
        rr.log(f"{base}/ee_target", rr.TransformAxes3D(axis_length=0.08, show_frame=False),
               static=True, recording=rec)
        rr.log(f"{base}/ee_target/point", rr.Points3D([[0.0, 0.0, 0.0]], colors=[green],
                                                       radii=[0.008]),
               static=True, recording=rec)
        rr.log(f"{base}/ee_frame", rr.TransformAxes3D(axis_length=0.05, show_frame=False),
               static=True, recording=rec)
        self._jnames = jnames

    # ---------------------------------------------------------------- per-tick rows
    def rows(self, tr: Trace, a: int, b: int, events: Sequence[Any] = (),
             last: bool = False) -> None:
        """Log ticks ``a .. b-1`` of ``tr`` (``last``: b is the run's end, its final arm pose
        is drawn too). ``events`` (all so far) set the in-transition flag of these rows."""
        if b <= a:
            if last and b > 0:
                self._arm_rows(tr, b, b, last)
            return
        base, label, col, p = self.base, self.info.label, self.color, self.plot_every
        idx = np.arange(a, b)
        plain = idx[idx % p == 0] if p > 1 else idx
        t = np.asarray(tr.t, dtype=float)
        tp = t[plain]
        for i in range(tr.q.shape[1]):
            self._series(f"{base}/torque/joint{i + 1}", tp, tr.tau[plain, i],
                         f"{label} τ {self._jnames[i]}", col)
            self._series(f"{base}/joints/q{i + 1}", tp, tr.q[plain, i],
                         f"{label} q {self._jnames[i]}", col)
        # Δτ needs the row before a; tick 0 has none.
        d0 = max(a, 1)
        if b > d0:
            didx = np.arange(d0, b)
            dtau = tr.tau[d0:b] - tr.tau[d0 - 1:b - 1]
            peak = np.abs(dtau).max(axis=1, initial=0.0)
            pidx, pk = _block_peaks(didx, peak[:, None], p)
            self._series(f"{base}/continuity/max_abs_dtau", t[pidx], pk[:, 0],
                         f"{label} max |Δτ| [N m]", col, width=2.0, policy="max")
            if tr.dt > 0:
                self._series(f"{base}/continuity/torque_rate", t[pidx], pk[:, 0] / tr.dt,
                             f"{label} torque rate [N m/s]", col, width=2.0, policy="max")
            if np.isfinite(peak).any():
                self._peak = max(self._peak, float(np.nanmax(peak)))
            jidx, jd = _block_peaks(didx, dtau, p)
            for i in range(tr.q.shape[1]):
                self._series(f"{base}/torque_change/joint{i + 1}", t[jidx], jd[:, i],
                             f"{label} Δτ {self._jnames[i]}", col, policy="minmax")
        for j, task in enumerate(tr.task_names):
            te = entity_label(task)
            self._series(f"{base}/activation/{te}", tp, tr.beta[plain, j], f"{label} β {task}", col)
            self._series(f"{base}/task_error/{te}", tp, tr.task_error[plain, j],
                         f"{label} e {task}", col)
        self._series(f"{base}/in_transition", tp, transition_flag(tp, events),
                     f"{label} in transition", col, width=1.0)
        titles = diagnostic_views()
        for entity, (values, policy) in diagnostic_values(tr, plain).items():
            self._series(f"{base}/{entity}", tp, values, f"{label} {titles[entity]}", col,
                         policy=policy)
        ends = np.array([t[a], t[b - 1]])
        for path, value, name, c in self._limits:
            self._series(path, ends, np.array([value, value]), name, c, width=1.0)
        self._arm_rows(tr, a, b, last)

    def _arm_steps(self, tr: Trace) -> int:
        if self.arm_every is not None:
            return max(1, int(self.arm_every))
        return max(1, int(round(1.0 / (VIEW_HZ * tr.dt)))) if tr.dt > 0 else 1

    def _arm_rows(self, tr: Trace, a: int, b: int, last: bool) -> None:
        rr, rec, base = self.rr, self.rec, self.base
        step = self._arm_steps(tr)
        idx = np.arange(a + (-a) % step, b, step)
        if last and b - 1 != (idx[-1] if len(idx) else self._arm_done):
            idx = np.append(idx, b - 1)  # the run's final pose
        if len(idx) == 0:
            return
        self._arm_done = int(idx[-1])
        t3 = np.asarray(tr.t[idx], dtype=float)
        g = self._geom
        if g is not None and self._qidx is not None:
            pos, quat = g.poses(np.nan_to_num(tr.q[idx]), self._qidx)
            for bi, body in enumerate(g.arm_bodies):
                bp = f"{base}/arm/{entity_label(g.body_names[body])}"
                rr.send_columns(bp, indexes=[rr.TimeColumn(TIMELINE, duration=t3)],
                                columns=rr.Transform3D.columns(translation=pos[:, bi],
                                                               quaternion=quat[:, bi]),
                                recording=rec)
                if bp not in self._styled:
                    self._styled.add(bp)
                    self.entities.append(bp)
        for path, pos, quat in ((f"{base}/ee_target", tr.ee_target[idx],
                                 getattr(tr, "ee_target_quat", None)),
                                (f"{base}/ee_frame", tr.ee_pos[idx], tr.ee_quat)):
            ok = np.isfinite(pos).all(1)
            if not ok.any():
                continue
            q = np.tile([1.0, 0.0, 0.0, 0.0], (len(idx), 1)) if quat is None else quat[idx].copy()
            q[~np.isfinite(q).all(1)] = [1.0, 0.0, 0.0, 0.0]  # no recorded orientation
            rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t3[ok])],
                            columns=rr.Transform3D.columns(translation=pos[ok],
                                                           quaternion=q[ok][:, [1, 2, 3, 0]]),
                            recording=rec)
            if path not in self._styled:
                self._styled.add(path)
                self.entities.append(path)

    # ---------------------------------------------------------------- events, paths
    def events(self, events: Sequence[Any]) -> None:
        """Log the events not logged yet (``events`` is the run's list so far): the events
        table, and ▶/◀ markers in the continuity plots at transition starts and ends."""
        rr, rec, base, label = self.rr, self.rec, self.base, self.info.label
        new = list(events[self._events_done:])
        if not new:
            return
        self._events_done += len(new)
        ev_t = np.array([e.t for e in new], dtype=float)
        text = [event_text(e, label) for e in new]
        level = ["ERROR" if e.kind in ("reflex", "powered_off") else
                 "WARN" if e.kind in ("fallback", "saturation") else "INFO" for e in new]
        rr.send_columns(f"{base}/events", indexes=[rr.TimeColumn(TIMELINE, duration=ev_t)],
                        columns=rr.TextLog.columns(text=text, level=level), recording=rec)
        if f"{base}/events" not in self._styled:
            self._styled.add(f"{base}/events")
            self.entities.append(f"{base}/events")
        if self.marker_level is not None:
            h_dtau = self.marker_level
        else:  # live: the largest step so far
            h_dtau = self._peak if self._peak > 0 else 0.5 * PANDA_TORQUE_RATE_LIMIT * 1e-3
        h_rate = 0.82 * RATE_AXIS_MAX  # between the limit and the top of the rate plot's axis
        lift = 1.04 + 0.05 * self.info.index  # runs' markers one over the other, not on top
        for kind, marker, what in (("transition_start", "right", "transition start"),
                                   ("transition_end", "left", "transition end"),
                                   ("task_inserted", "up", "task inserted"),
                                   ("task_removed", "down", "task removed"),
                                   ("reflex", "cross", "reflex: powered off")):
            ts = np.array([e.t for e in new if e.kind == kind], dtype=float)
            self._points(f"{base}/continuity/{kind}", ts, np.full(len(ts), h_dtau * lift),
                         f"{label} {what}", marker)
            self._points(f"{base}/continuity/rate_{kind}", ts, np.full(len(ts), h_rate * lift),
                         f"{label} {what}", marker)

    def finish(self, tr: Trace) -> None:
        """The EE and target paths of the whole run (static line strips)."""
        rr, rec, base = self.rr, self.rec, self.base
        N = tr.n_ticks
        if N == 0:
            return
        step = max(1, int(round(1.0 / (VIEW_HZ * tr.dt)))) if tr.dt > 0 else 1
        idx = np.append(np.arange(0, N, step), N - 1)
        for path, arr, color, radius in ((f"{base}/ee_path", tr.ee_pos, self.color, 0.004),
                                         (f"{base}/ee_target_path", tr.ee_target,
                                          [40, 200, 40, 255], 0.003)):
            pts = arr[idx]
            pts = pts[np.isfinite(pts).all(1)]
            if len(pts) >= 2:
                rr.log(path, rr.LineStrips3D([pts], colors=[color], radii=radius), static=True,
                       recording=rec)
