"""Figures of merit of a run, computed from a :class:`~hqp_bench.signals.trace.Trace` alone."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from hqp_bench.model.drives import first_reflex, powered_off_at
from hqp_bench.runs.realtime import longest_hold
from hqp_bench.signals.registry import SIGNALS
from hqp_bench.signals.trace import Trace


def _nanmin(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmin(a)) if a.size and np.isfinite(a).any() else float("nan")


def _nanmax(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmax(a)) if a.size and np.isfinite(a).any() else float("nan")


@dataclass
class RunMetrics:
    """The summary table's columns for one run (SI units; angles in degrees where named)."""

    ticks: int
    duration: float
    max_dtau: float  # largest per-tick torque change over all joints (Nm)
    max_dtau_per_joint: list[float]  # Nm
    max_torque_rate_per_joint: list[float]  # Nm/s (per-tick change / dt)
    peak_torque_per_joint: list[float]  # Nm
    tracking_rms: dict[str, float]  # task-error RMS while the task is in use
    min_obstacle_distance: float  # m, NaN without obstacles
    min_manipulability: float  # of the EE task, NaN without one
    max_ee_deviation: float  # m, peak |EE position - EE task target|, NaN without an EE task
    max_joint_excursion_deg: list[float]  # past the soft limits (0 = never), per joint
    max_abs_q_deg: list[float]
    qp_per_tick_mean: float
    qp_per_tick_max: int
    tick_mean_s: float
    tick_p50_s: float
    tick_p99_s: float
    tick_max_s: float
    over_budget_share: float  # controller steps over 0.5 ms
    deadline_miss_share: float  # ticks on which the drives held the previous torque (realtime)
    solver_failures: int  # ticks on the fallback
    saturated_ticks: int
    events: int
    interrupted: bool = False
    error: str = ""
    # the host just before the run (meta["host"], machine.host_state; NaN in older recordings)
    host_probe_us: float = float("nan")  # µs per Panda mj_step: the host's speed then
    host_loadavg_1min: float = float("nan")
    tick_std_s: float = float("nan")  # standard deviation of the controller step
    # the largest priority violation of a kept task on a transition tick (docs/transitions.md,
    # "Priority violation"; m/s² or rad/s²); NaN where it was not measured
    priority_violation: float = float("nan")
    # the drives (meta["drives"], hqp_bench.model.drives): when a reflex switched them off
    # (s, None: never), that reflex ({kind, joint, value, limit, unit, t}), and the largest
    # |dτ/dt| of the command over its limit while they applied it (NaN without a limit)
    powered_off_at: float | None = None
    reflex: dict | None = None
    torque_rate_fraction: float = float("nan")
    # realtime: the most ticks in a row on a held torque (0 unpaced)
    longest_hold_ticks: int = 0
    extra: dict = field(default_factory=dict)  # figures of registered signals named otherwise

    def as_dict(self) -> dict:
        return asdict(self)


_FIELD_NAMES = {f.name for f in fields(RunMetrics)}


def _nanmean(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmean(a)) if a.size and np.isfinite(a).any() else float("nan")


#: how a signal's ``summary`` reduces its column (NaN rows left out; all NaN: NaN)
_REDUCE = {"min": _nanmin, "max": _nanmax, "mean": _nanmean}


def compute(trace: Trace, soft_limits: tuple[np.ndarray, np.ndarray] | None = None,
            budget: float = 0.5e-3) -> RunMetrics:
    """All figures of one trace. ``soft_limits`` (q_min, q_max) default to the trace's meta."""
    N = trace.n_ticks
    tau = trace.tau[:N]
    dtau = np.abs(np.diff(tau, axis=0)) if N > 1 else np.zeros((1, tau.shape[1]))
    rms = {}
    for j, name in enumerate(trace.task_names):
        e = trace.task_error[:N, j]
        e = e[np.isfinite(e)]
        if e.size:
            rms[name] = float(np.sqrt(np.mean(e * e)))
    if soft_limits is None and "soft_limits" in trace.meta:
        sl = trace.meta["soft_limits"]
        soft_limits = (np.asarray(sl["q_min"], float), np.asarray(sl["q_max"], float))
    q = trace.q[:N]
    if soft_limits is not None and N:  # (no tick: no excursion, and no max of nothing)
        lo, hi = soft_limits
        past = np.maximum(lo - q, q - hi)
        excursion = np.degrees(np.maximum(past.max(axis=0), 0.0)).tolist()
    else:
        excursion = [0.0] * q.shape[1]
    reflex = first_reflex(trace.events)
    st = trace.solve_time[:N]
    st = st[np.isfinite(st)]
    pct = (lambda p: float(np.percentile(st, p))) if st.size else (lambda p: float("nan"))
    host = trace.meta.get("host") if isinstance(trace.meta.get("host"), dict) else {}
    # the signals' own figures (registry `summary`): a RunMetrics field, else in `extra`
    summaries: dict = {}
    extra: dict = {}
    for sig in SIGNALS.values():
        if sig.summary is not None:
            figure, how = sig.summary
            value = _REDUCE[how](getattr(trace, sig.name)[:N])
            (summaries if figure in _FIELD_NAMES else extra)[figure] = value
    return RunMetrics(
        ticks=N,
        duration=N * trace.dt,
        max_dtau=float(dtau.max()) if dtau.size else 0.0,
        max_dtau_per_joint=dtau.max(axis=0).tolist(),
        max_torque_rate_per_joint=(dtau.max(axis=0) / trace.dt).tolist(),
        peak_torque_per_joint=np.abs(tau).max(axis=0).tolist() if N else [],
        tracking_rms=rms,
        **summaries,
        max_ee_deviation=_nanmax(np.linalg.norm(trace.ee_pos[:N] - trace.ee_target[:N], axis=1)),
        max_joint_excursion_deg=excursion,
        max_abs_q_deg=np.degrees(np.abs(q).max(axis=0)).tolist() if N else [],
        qp_per_tick_mean=float(trace.n_qp[:N].mean()) if N else 0.0,
        qp_per_tick_max=int(trace.n_qp[:N].max()) if N else 0,
        tick_mean_s=float(st.mean()) if st.size else float("nan"),
        tick_p50_s=pct(50),
        tick_p99_s=pct(99),
        tick_max_s=float(st.max()) if st.size else float("nan"),
        over_budget_share=float(np.mean(st > budget)) if st.size else 0.0,
        deadline_miss_share=float(np.mean(trace.deadline_missed[:N])) if N else 0.0,
        solver_failures=int(np.count_nonzero(trace.fallback[:N])),
        saturated_ticks=int(np.count_nonzero(trace.saturated[:N])),
        events=len(trace.events),
        interrupted=bool(trace.interrupted),
        error=trace.error,
        host_probe_us=_meta_float(host, "probe_us"),
        host_loadavg_1min=_meta_float(host, "loadavg_1min"),
        tick_std_s=float(st.std()) if st.size else float("nan"),
        powered_off_at=powered_off_at(trace.events),
        reflex=reflex.as_dict() if reflex is not None else None,
        torque_rate_fraction=torque_rate_fraction(trace, dtau, reflex),
        longest_hold_ticks=longest_hold(trace.deadline_missed[:N]),
        extra=extra,
    )


def torque_rate_fraction(trace: Trace, dtau: np.ndarray, reflex=None) -> float:
    """The largest ``|τ_k - τ_{k-1}| / dt`` of the commanded torque over its per-joint limit
    (``meta["drives"]["torque_rate"]``), over the ticks the drives checked: from the second
    tick up to a reflex's tick (included; after it they apply nothing). NaN without a limit."""
    drives = trace.meta.get("drives")
    limit = drives.get("torque_rate") if isinstance(drives, dict) else None
    if not limit or trace.n_ticks < 2 or len(limit) != dtau.shape[1]:
        return float("nan")
    rows = dtau
    if reflex is not None:  # dtau row i is the change into tick i + 1
        rows = dtau[:max(1, int(round(reflex.t / trace.dt)))]
    return float((rows / trace.dt / np.asarray(limit, dtype=float)).max())


def _meta_float(d: dict, key: str) -> float:
    try:
        return float(d.get(key))
    except (TypeError, ValueError):
        return float("nan")


def host_note(m: RunMetrics) -> str:
    """`` (host probe 9.8 µs/mj_step, load 1.2)`` beside a run's timings, or "" without."""
    parts = []
    if np.isfinite(m.host_probe_us):
        parts.append(f"host probe {m.host_probe_us:.1f} µs/mj_step")
    if np.isfinite(m.host_loadavg_1min):
        parts.append(f"load {m.host_loadavg_1min:.1f}")
    return f" ({', '.join(parts)})" if parts else ""


def distance_cm(d: float) -> str:
    """A signed distance in cm for a summary: ``18.0 cm``, ``-1.2 cm (penetration)``,
    ``0.0 cm (contact)`` for a contact that rounds to zero (never ``-0.0``)."""
    v = d * 100.0
    if v < 0 and round(v, 1) == 0:
        return "0.0 cm (contact)"
    return f"{v:.1f} cm" + (" (penetration)" if v < 0 else "")
