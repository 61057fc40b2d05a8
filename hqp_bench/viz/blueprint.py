"""The one layout of ``hqp-bench view`` and of the live stream (:func:`blueprint`), and its
vocabulary: entity names, the runs' colours, the diagnostic views (the registered signals with
a ``plot``), what the layout knows of a run (:class:`RunInfo`).

The blueprint: the 3D arm(s) and one events table per run on the left; tabs on the right,
"Torque continuity" first, then τ and Δτ per joint (runs overlaid), tasks, joints,
diagnostics. One colour per run, named in the view titles; views without data left out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from hqp_bench.robots.panda import PANDA_LIMITS
from hqp_bench.signals.registry import SIGNALS
from hqp_bench.signals.trace import Trace

__all__ = ["blueprint", "RunInfo", "run_info", "entity_label", "diagnostic_views",
           "diagnostic_values", "scenes", "color_key", "EE_ERROR", "KEY_ENTITY", "VIEW_HZ",
           "TIMELINE", "PANDA_TORQUE_RATE_LIMIT"]

VIEW_HZ = 60.0  # rate of the 3D poses in `hqp-bench view`
TIMELINE = "sim_time"
# N m/s per joint: Franka's documented limit on dτ/dt (a run's own: meta["drives"], meta.py)
PANDA_TORQUE_RATE_LIMIT = PANDA_LIMITS.torque_rate[0]
EYE_POSITION, EYE_TARGET = [1.35, -0.35, 0.95], [0.25, 0.15, 0.42]  # 3-D camera with obstacles
MARKED_EVENTS = ("transition_start", "transition_end", "task_inserted", "task_removed", "reflex")
RATE_AXIS_MAX = 1.5 * PANDA_TORQUE_RATE_LIMIT  # the rate plot shows the limit and what is under it

# One clearly different colour per run on the viewer's dark background, named in view titles
# (twelve: `make run`'s ten runs and two more without a repeat).
RUN_COLORS: list[tuple[tuple[int, int, int], str]] = [
    ((70, 150, 255), "blue"), ((255, 140, 20), "orange"), ((60, 200, 90), "green"),
    ((235, 80, 200), "magenta"), ((230, 220, 60), "yellow"), ((60, 220, 220), "cyan"),
    ((240, 70, 70), "red"), ((170, 120, 255), "violet"), ((160, 230, 120), "lime"),
    ((255, 170, 190), "pink"), ((190, 150, 100), "tan"), ((235, 235, 235), "white")]
COLOR_KEY_MAX = 4  # view titles name the runs' colours up to this many runs; beyond: the key view
CONTROLLER_BUDGET_MS = 0.5  # the 2 kHz tick's budget, a line in the controller-time plot
CONTROLLER_AXIS_MS = 2 * CONTROLLER_BUDGET_MS  # host stalls above this leave the plot

EE_ERROR = "ee_error"  # |EE position - EE target|: a diagnostic derived from two signals


def diagnostic_views() -> dict[str, str]:
    """Per-run diagnostics (entity under the run's path -> view title; a view only with data):
    every registered signal with a ``plot`` (:mod:`hqp_bench.signals.registry`), then the EE
    position error."""
    out = {sig.plot.entity: sig.plot.title for sig in SIGNALS.values() if sig.plot is not None}
    out[EE_ERROR] = "EE position error [m]"
    return out


def diagnostic_values(tr: Trace, rows: Any) -> dict[str, tuple[np.ndarray, str | None]]:
    """Entity -> (values at ``rows``, Rerun aggregation policy) of every diagnostic view."""
    out: dict[str, tuple[np.ndarray, str | None]] = {}
    for sig in SIGNALS.values():
        if sig.plot is not None:
            out[sig.plot.entity] = (getattr(tr, sig.name)[rows] * sig.plot.scale, sig.plot.policy)
    out[EE_ERROR] = (np.linalg.norm(tr.ee_pos[rows] - tr.ee_target[rows], axis=1), None)
    return out


def entity_label(label: str) -> str:
    """A run label usable as one entity-path part (letters, digits, ``_-.``)."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(label)).strip("_")
    return out or "run"


@dataclass
class RunInfo:
    """What the blueprint needs to know of one run: label, position among the runs shown (its
    colour; run 0 is the solid arm, later runs are ghosts), joints, the tasks and diagnostics
    that have data (views without data for any run shown are left out)."""

    label: str
    index: int
    n_joints: int
    tasks: list[str] = field(default_factory=list)  # task names with data
    signals: list[str] = field(default_factory=list)  # diagnostic_views() keys with data
    scene: str = ""  # the scenario's name: runs of one scenario share a 3-D view
    ghost: bool | None = None  # drawn as a ghost (default: every run after the first)
    max_dtau: float = float("nan")  # the run's largest |Δτ| [N m] (a finished run's)
    q_range: list[tuple[float, float]] = field(default_factory=list)  # per joint, rad

    @property
    def is_ghost(self) -> bool:
        return self.index > 0 if self.ghost is None else self.ghost

    @property
    def base(self) -> str:
        return f"runs/{entity_label(self.label)}"

    @property
    def rgb(self) -> tuple[int, int, int]:
        return RUN_COLORS[self.index % len(RUN_COLORS)][0]

    @property
    def color_name(self) -> str:
        return RUN_COLORS[self.index % len(RUN_COLORS)][1]


def run_info(label: str, index: int, trace: Trace) -> RunInfo:
    """The :class:`RunInfo` of a finished run: tasks and diagnostics with at least one value."""
    N = trace.n_ticks
    tasks = [name for j, name in enumerate(trace.task_names)
             if np.isfinite(trace.beta[:N, j]).any() or np.isfinite(trace.task_error[:N, j]).any()]
    data = diagnostic_values(trace, slice(0, N))
    signals = [k for k in diagnostic_views() if np.isfinite(data[k][0]).any()]
    q = trace.q[:N]
    dtau = np.abs(np.diff(trace.tau[:N], axis=0)) if N > 1 else np.zeros((0, 1))
    with np.errstate(all="ignore"):
        max_dtau = float(np.nanmax(dtau)) if np.isfinite(dtau).any() else float("nan")
        q_range = [(float(np.nanmin(q[:, j])), float(np.nanmax(q[:, j])))
                   if np.isfinite(q[:, j]).any() else (float("nan"), float("nan"))
                   for j in range(q.shape[1])]
    scene = str((trace.meta or {}).get("scenario_name", "")) if isinstance(trace.meta, dict) else ""
    return RunInfo(label, index, trace.q.shape[1], tasks, signals, scene=scene,
                   max_dtau=max_dtau, q_range=q_range)


def _q_axis(infos: Sequence[RunInfo], j: int):
    """The y range of joint j's plot: the runs' own motion with a margin (the model's ±2.9 rad
    limits would flatten it), or None (Rerun's own) without data (the live stream)."""
    import rerun.blueprint as rrb

    spans = [i.q_range[j] for i in infos if len(i.q_range) > j and np.isfinite(i.q_range[j]).all()]
    if not spans:
        return None
    lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
    pad = max(0.15 * (hi - lo), 0.05)
    return rrb.ScalarAxis(range=(lo - pad, hi + pad))


def _title(base: str, infos: Sequence[RunInfo], n_runs: int, peaks: bool = False) -> str:
    """A view title with the colour key of its runs (the plots' legends are hidden: they
    covered data); with one run shown in all, just its label; with more than
    :data:`COLOR_KEY_MAX` runs, none (a title that long is cut: the "Runs" view has the key).
    ``peaks``: each run's largest |Δτ| beside its colour (a small one is hidden under a large
    one in the plot)."""
    if n_runs < 2:
        return f"{base}  —  {infos[0].label}" if infos else base
    def peak(i: RunInfo) -> str:
        return f" {i.max_dtau:.3g}" if peaks and np.isfinite(i.max_dtau) else ""
    if len(infos) > COLOR_KEY_MAX:
        return (f"{base}  —  {len(infos)} runs (colours{', largest |Δτ|' if peaks else ''}: "
                f"the Runs view)")
    return f"{base}  —  " + "  ·  ".join(f"{i.color_name}: {i.label}{peak(i)}" for i in infos)


def color_key(infos: Sequence[RunInfo]) -> str:
    """Markdown of the runs' colours (the "Runs" view of a recording of many runs)."""
    rows = ["| colour | run | scenario | largest \\|Δτ\\| [N m] |", "|---|---|---|---|"]
    rows += [f"| {i.color_name} | {i.label} | {i.scene or '–'} | "
             f"{f'{i.max_dtau:.4g}' if np.isfinite(i.max_dtau) else '–'} |" for i in infos]
    return "\n".join(rows)


def blueprint(infos: Sequence[RunInfo]):
    """The layout of ``hqp-bench view`` and of the live stream (one function for both).

    Left: the 3-D arm(s) over one events table per run. Right, in tabs: **Torque continuity**
    (first: per run the largest |Δτ| over the joints per tick, and the torque rate against the
    Panda's 1,000 N m/s limit, with ▶/◀ markers at transition starts/ends), τ and Δτ per joint
    (runs overlaid), tasks (β, error), joints with limits, diagnostics with data. Every series
    has its run's colour; legends are off and each title names the colours.
    """
    import rerun.blueprint as rrb

    infos = list(infos)
    nolegend = rrb.PlotLegend(visible=False)

    def ts(name: str, rels: Sequence[str], runs: Sequence[RunInfo] | None = None,
           peaks: bool = False, note: str = "", **kw: Any) -> Any:
        """A plot; its title: name, the colour key, then ``note`` (what the cut may lose)."""
        runs = infos if runs is None else runs
        title = _title(name, runs, len(infos), peaks) + (f"   ({note})" if note else "")
        return rrb.TimeSeriesView(name=title, origin="/",
                                  plot_legend=nolegend,
                                  contents=[f"+ {i.base}/{rel}" for i in runs for rel in rels],
                                  **kw)

    continuity = rrb.Vertical(
        ts("Largest |Δτ| per tick [N m]",
           ["continuity/max_abs_dtau"] + [f"continuity/{k}" for k in MARKED_EVENTS],
           peaks=True, note="over the joints; ▶ ◀ transition start, end; ▲ ▼ task inserted, "
           "removed"),
        ts("Torque rate [N m/s]",
           ["continuity/torque_rate", "continuity/torque_rate_limit"]
           + [f"continuity/rate_{k}" for k in MARKED_EVENTS],
           note="largest over the joints; grey: the drives' limit; steps above it leave "
           "the plot; ✕ a reflex",
           axis_y=rrb.ScalarAxis(range=(0.0, RATE_AXIS_MAX))),
        name="Torque continuity",
    )
    nj = max((i.n_joints for i in infos), default=0)
    per_joint = lambda what, unit, rel: rrb.Grid(  # noqa: E731
        *[ts(f"{what} joint{j + 1} [{unit}]", [f"{rel}/joint{j + 1}"]) for j in range(nj)],
        grid_columns=2, name=f"{what} per joint")
    tasks: list[str] = []
    for inf in infos:
        tasks += [t for t in inf.tasks if t not in tasks]
    task_views = []
    for task in tasks:
        runs = [i for i in infos if task in i.tasks]
        te = entity_label(task)
        task_views += [ts(f"β {task}", [f"activation/{te}"], runs),
                       ts(f"task error {task}", [f"task_error/{te}"], runs)]
    tabs = [continuity, per_joint("τ", "N m", "torque"), per_joint("Δτ", "N m", "torque_change")]
    if task_views:
        tabs.append(rrb.Vertical(rrb.Grid(*task_views, grid_columns=2),
                                 ts("In transition (1 while a stack transition runs)",
                                    ["in_transition"]),
                                 row_shares=[6, 1], name="Tasks"))
    if nj:
        tabs.append(rrb.Grid(*[ts(f"q{j + 1} [rad]", [f"joints/q{j + 1}/**"],
                                  note="grey: hard limits, amber: soft; the axis spans the "
                                  "motion", axis_y=_q_axis(infos, j))
                               for j in range(nj)],
                             grid_columns=2, name="Joints"))
    diag = []
    for key, title in diagnostic_views().items():
        runs = [i for i in infos if key in i.signals]
        if not runs:
            continue
        if key == "controller_time":  # the budget in sight, host stalls off the plot
            diag.append(ts(title, [key, f"{key}_budget"], runs,
                           note=f"grey: the {CONTROLLER_BUDGET_MS:g} ms budget; host stalls "
                           f"above {CONTROLLER_AXIS_MS:g} ms leave the plot",
                           axis_y=rrb.ScalarAxis(range=(0.0, CONTROLLER_AXIS_MS))))
        else:
            diag.append(ts(title, [key], runs))
    if diag:
        tabs.append(rrb.Vertical(*diag, name="Diagnostics"))
    spaces = [_space(rrb, runs, scene) for scene, runs in scenes(infos).items()]
    space = spaces[0] if len(spaces) == 1 else rrb.Tabs(*spaces, active_tab=0)
    from rerun.blueprint.encodings import TextLogColumn

    # one events table for every run (one per run squeezed the 3-D view into a strip); each
    # row's text names its run (the entity column would be cut to "/run...")
    columns = rrb.TextLogColumns(text_log_columns=[
        TextLogColumn("entitypath", visible=False), TextLogColumn("loglevel"),
        TextLogColumn("body")])
    events = rrb.TextLogView(name=f"Events — {infos[0].label}" if len(infos) == 1 else
                             "Events (each row: time, run, event)", origin="/",
                             columns=columns, contents=[f"+ {i.base}/events" for i in infos])
    left_views = [space, events]
    if len(infos) > COLOR_KEY_MAX:
        left_views.insert(1, rrb.TextDocumentView(name="Runs", origin="/",
                                                  contents=[f"+ {KEY_ENTITY}"]))
    left = rrb.Vertical(*left_views, row_shares=[3, 1, 1][:len(left_views)])
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Tabs(*tabs, active_tab=0), column_shares=[2, 3]),
        collapse_panels=True,
    )


KEY_ENTITY = "runs_key"  # the colour key of a recording of many runs (a markdown TextDocument)


def scenes(infos: Sequence[RunInfo]) -> dict[str, list[RunInfo]]:
    """The runs grouped by scenario (one 3-D view each: arms of different scenes are not
    overlaid), in the order of their first run; runs without a scenario name form one."""
    out: dict[str, list[RunInfo]] = {}
    for i in infos:
        out.setdefault(i.scene, []).append(i)
    return out


def _space(rrb, infos: Sequence[RunInfo], scene: str):
    """The 3-D view of one scene's runs: the first solid, the others ghosts over it."""
    if not infos:
        return rrb.Spatial3DView(name="Arm", origin="/")
    if len(infos) > 1:
        name = (f"Arm — {infos[0].label} ({infos[0].color_name}, solid)"
                + "".join(f" · {i.label} ({i.color_name} ghost)" for i in infos[1:]))
    else:
        name = f"Arm — {infos[0].label}"
    # With obstacles: arm, obstacles and the EE path in sight, from the front-right and a
    # little above (Rerun's own framing hides them behind the arm); else Rerun's framing.
    eye = rrb.EyeControls3D(kind="orbital", position=EYE_POSITION, look_target=EYE_TARGET,
                            eye_up=[0.0, 0.0, 1.0]) if any(
        "obstacle_distance" in i.signals for i in infos) else None
    return rrb.Spatial3DView(name=name, origin="/", eye_controls=eye,
                             contents=[f"+ {i.base}/{rel}" for i in infos
                                       for rel in ("arm/**", "obstacles/**", "ee_path",
                                                   "ee_target_path", "ee_target/**",
                                                   "ee_frame/**")])
