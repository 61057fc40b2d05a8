"""Every transition strategy on every scenario, side by side (``hqp-bench strategies``).

Each (scenario, strategy) pair is one variant of the campaign engine
(:mod:`hqp_bench.runs.sweep.engines`, in parallel): the scenario with ``controller.strategy``
and every event's ``strategy`` set to the strategy, the drives' reflexes off (``REFLEXES_OFF``),
run with the priority violation measured (:mod:`hqp_bench.control.priority`). A pair the strategy cannot carry out is not run: its row
says ``not applicable: <reason>`` (the controller's :class:`NotApplicable` at the request, or a
scenario without a stack change: its avoidance rows are blended in and out by eq. 11 whatever
the strategy, so only ``continuous`` and ``abrupt`` run there). ``abrupt`` runs as the paper's
"without transition" everywhere (``hqp-bench run --abrupt``: the avoidance rows switched too).
Writes ``strategies.csv``, ``strategies.md`` and ``strategies.png`` (with ``record``: each
run's MCAP in ``runs/`` and ``strategies_dtau.png``, the torque step of every tick).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

#: the columns of strategies.csv, in order
COLUMNS = ("scenario", "strategy", "status", "max_dtau", "max_torque_rate", "priority_violation",
           "tracking_rms", "tick_mean_s", "tick_std_s", "tick_p99_s", "qp_per_tick_mean")
#: shipped scenarios made to tell the strategies apart (not experiments of the paper)
EXTRA_SCENARIOS = ("swap_deep", "replace", "swap_limits")
# Every pair runs with the drives' reflexes off (REFLEXES_OFF), so that a strategy's whole
# transition is measured: with them on, a strategy that jumps powers the arm off at its first
# step and the rest of its torque goes unmeasured (swap3's interpolate: 12.2 Nm at the trip
# instead of its 46.9 Nm); the experiments (``make run``) show the power-off itself.
NO_CHANGE = ("not applicable: the scenario has no stack change (its avoidance rows are blended "
             "by eq. 11 whatever the strategy; a strategy carries out stack changes)")
#: the strategy that runs as ``run --abrupt`` does
ABRUPT = "abrupt"


@dataclass
class Pair:
    """One (scenario, strategy) cell: its validated scenario, and its row once known."""

    scenario: str
    strategy: str
    overrides: list[str]
    loaded: object = None  # the validated Scenario
    abrupt: bool = False  # run as ``run --abrupt`` (the avoidance rows switched too)
    row: dict = field(default_factory=dict)


def default_scenarios() -> list[str]:
    """The scenarios of the shipped experiments (``make run``), in their order, then
    :data:`EXTRA_SCENARIOS`."""
    from hqp_bench.runs.report import EXPERIMENTS

    out: list[str] = []
    for _, scen, _, _ in EXPERIMENTS:
        if scen not in out:
            out.append(scen)
    return out + [s for s in EXTRA_SCENARIOS if s not in out]


def pairs_of(scenarios: Iterable[str], strategies: Iterable[str],
             sets: Iterable[str] = ()) -> list[Pair]:
    """Every pair, validated (``sets``: overrides for every run); a :class:`~hqp_bench.scenario.errors.ScenarioError` for a
    scenario that does not validate. Rows of the pairs that are not applicable are filled."""
    from hqp_bench.scenario.build import build
    from hqp_bench.scenario.drives import REFLEXES_OFF
    from hqp_bench.scenario.errors import StrategyNotApplicable
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario
    from hqp_bench.transition.strategies import NotApplicable

    out = []
    for scen in scenarios:
        path = resolve_scenario(scen)
        base = load_scenario(path, list(sets))
        for name in strategies:
            overrides = [REFLEXES_OFF] + list(sets) + [f"controller.strategy={name}"] + [
                f"events[{i}].strategy={name}" for i in range(len(base.events))]
            pair = Pair(base.name, name, overrides, abrupt=name == ABRUPT)
            try:
                pair.loaded = load_scenario(path, overrides)
            except StrategyNotApplicable as exc:  # the scenario check's (the usual way)
                pair.loaded = base
                pair.row = {"status": f"not applicable: {exc.reason.partition(': ')[2]}"}
            else:
                if not base.events and name not in ("continuous", ABRUPT):
                    pair.row = {"status": NO_CHANGE}
                else:
                    try:  # the controller's own check at the request (the same facts)
                        build(pair.loaded)
                    except NotApplicable as exc:
                        pair.row = {"status": f"not applicable: {str(exc).partition(': ')[2]}"}
            out.append(pair)
    return out


def run_pairs(pairs: list[Pair], workers: int, record_dir: Path | None = None) -> None:
    """Run every pair without a row on the process pool of the campaign engine."""
    from hqp_bench.runs.sweep.engines import processes
    from hqp_bench.runs.sweep.spec import Variant, scenario_hash
    from hqp_bench.runs.sweep.worker import make_task

    todo, tasks = {}, []
    for i, p in enumerate(pairs):
        if p.row:
            continue
        v = Variant(i, f"{p.scenario}-{p.strategy}", {"strategy": p.strategy}, None, p.overrides,
                    p.loaded, scenario_hash(p.loaded))
        path = str(recording_path(record_dir, p)) if record_dir else None
        task = make_task(v, path, "all" if record_dir else "none", f"hqp-bench strategies ({v.id})")
        task["measure_priority"] = True
        task["abrupt"] = p.abrupt
        todo[v.hash] = p
        tasks.append(task)
    for row in processes(tasks, workers):
        if row.get("interrupted"):
            raise KeyboardInterrupt
        todo[row["hash"]].row = row


def recording_path(record_dir: Path, p: Pair) -> Path:
    """``DIR/runs/<scenario>-<strategy>.mcap``."""
    return Path(record_dir) / f"{p.scenario}-{p.strategy}.mcap"


def csv_row(p: Pair) -> dict:
    """The strategies.csv row of a pair (empty cells where nothing was measured)."""
    r = p.row
    status = r.get("status", "")
    if status == "failed":
        status = f"failed: {r.get('error', '')}"
    rms = ";".join(f"{k.partition('.')[2]}={v:.4g}" for k, v in r.items()
                   if k.startswith("tracking_rms.") and v is not None
                   and not k.endswith(":singular") and k.partition(".")[2] not in
                   ("joint_limits", "obstacles"))
    cells = {"scenario": p.scenario, "strategy": p.strategy, "status": status,
             "max_dtau": r.get("max_dtau"), "max_torque_rate": r.get("max_torque_rate"),
             "priority_violation": r.get("priority_violation"), "tracking_rms": rms,
             "tick_mean_s": r.get("tick_mean_s"), "tick_std_s": r.get("tick_std_s"),
             "tick_p99_s": r.get("tick_p99_s"), "qp_per_tick_mean": r.get("qp_per_tick_mean")}
    return {k: ("" if v is None else v) for k, v in cells.items()}


def csv_text(pairs: list[Pair]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for p in pairs:
        w.writerow(csv_row(p))
    return buf.getvalue()


def _num(v, fmt: str, scale: float = 1.0) -> str:
    if v in ("", None) or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(float(v) * scale, fmt)


def markdown_table(pairs: list[Pair]) -> str:
    """The table of every pair (timings in ms, mean ± std and p99)."""
    head = ["scenario", "strategy", "status", "max Δτ/tick (Nm)", "max dτ/dt (Nm/s)",
            "priority violation", "tracking RMS", "ctrl mean ± std (ms)", "p99 (ms)", "QP/tick"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in pairs:
        r = csv_row(p)
        ran = r["status"] in ("ok", "fallback")
        status = r["status"].replace("|", "\\|")
        cells = [r["scenario"], r["strategy"], status,
                 _num(r["max_dtau"], ".4f"), _num(r["max_torque_rate"], ".1f"),
                 _num(r["priority_violation"], ".2e"), r["tracking_rms"].replace(";", ", ") or "–",
                 f"{_num(r['tick_mean_s'], '.3f', 1e3)} ± {_num(r['tick_std_s'], '.3f', 1e3)}"
                 if ran else "–", _num(r["tick_p99_s"], ".3f", 1e3), _num(r["qp_per_tick_mean"], ".2f")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(pairs: list[Pair], path: Path) -> Path:
    """Grouped bars per scenario: max Δτ per tick, priority violation, controller time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = list(dict.fromkeys(p.scenario for p in pairs))
    strategies = list(dict.fromkeys(p.strategy for p in pairs))
    fig, axes = plt.subplots(3, 1, figsize=(max(7.0, 1.6 * len(scenarios) + 3), 8.5), sharex=True)
    width = 0.8 / max(1, len(strategies))
    panels = (("max_dtau", "max Δτ per tick (Nm)", 1.0), ("priority_violation",
              "priority violation (m/s², rad/s²)", 1.0), ("tick_mean_s", "controller (ms): mean + std", 1e3))
    for ax, (key, label, scale) in zip(axes, panels):
        for k, name in enumerate(strategies):
            xs, ys, errs = [], [], []
            for i, scen in enumerate(scenarios):
                row = next((p.row for p in pairs if p.scenario == scen and p.strategy == name), {})
                v = row.get(key)
                if row.get("status") in ("ok", "fallback") and v is not None:
                    xs.append(i + (k - (len(strategies) - 1) / 2) * width)
                    ys.append(max(float(v) * scale, 1e-16))
                    errs.append(float(row.get("tick_std_s") or 0.0) * scale if key == "tick_mean_s" else 0.0)
            # the std only upwards: a host stall makes it larger than the mean
            ax.bar(xs, ys, width, yerr=[[0.0] * len(errs), errs] if key == "tick_mean_s" else None,
                   label=name, color=_colour(name))
        ax.set_ylabel(label, fontsize=8)
        if key != "tick_mean_s":
            ax.set_yscale("log")
    axes[0].legend(ncol=len(strategies), fontsize=7, loc="upper center", bbox_to_anchor=(0.5, 1.3),
                   frameon=False)
    axes[-1].set_xticks(np.arange(len(scenarios)), scenarios, fontsize=8)
    axes[0].set_title("Strategies side by side (missing bar: not applicable, or 0)", fontsize=9, pad=28)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _colour(strategy: str) -> str:
    """One colour per registered strategy, the same in every panel and figure."""
    from hqp_bench.transition.strategies import STRATEGIES

    names = list(STRATEGIES)
    i = names.index(strategy) if strategy in names else len(names)
    return f"C{i % 10}"


def dtau_figure(pairs: list[Pair], record_dir: Path, path: Path) -> Path | None:
    """The largest per-joint torque change of every tick over time, per strategy, one panel
    per scenario with a stack change (from the recordings in ``record_dir``); None without."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from hqp_bench.io.record import load

    ran = [p for p in pairs if p.row.get("status") in ("ok", "fallback")
           and recording_path(record_dir, p).is_file()]
    scenarios = list(dict.fromkeys(p.scenario for p in ran if p.loaded.events))
    if not scenarios:
        return None
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(8, 2.6 * len(scenarios)), squeeze=False)
    for ax, scen in zip(axes[:, 0], scenarios):
        for p in ran:
            if p.scenario != scen:
                continue
            tr = load(recording_path(record_dir, p))
            d = np.abs(np.diff(tr.tau[:tr.n_ticks], axis=0)).max(axis=1)
            ax.semilogy(tr.t[1:tr.n_ticks], np.maximum(d, 1e-9), lw=0.7, label=p.strategy,
                        color=_colour(p.strategy))
        ax.set_title(scen, fontsize=9)
        ax.set_ylabel("max |Δτ| per tick (Nm)", fontsize=8)
        ax.legend(fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _get(pairs: list[Pair], scen: str, strat: str, key: str) -> float:
    for p in pairs:
        if p.scenario == scen and p.strategy == strat and p.row.get("status") in ("ok", "fallback"):
            v = p.row.get(key)
            return float(v) if v is not None else float("nan")
    return float("nan")


def findings(pairs: list[Pair]) -> list[str]:
    """The summary's sentences, each computed from the rows: the paper's method against
    ``interpolate`` ([7]) and against the soft priorities, its largest torque step."""
    lines = []
    for scen in dict.fromkeys(p.scenario for p in pairs if p.loaded.events):
        c, i = _get(pairs, scen, "continuous", "max_dtau"), _get(pairs, scen, "interpolate", "max_dtau")
        if math.isfinite(c) and math.isfinite(i):
            line = (f"- {scen}: largest torque step per tick {c:.4f} Nm with the paper's method, "
                    f"{i:.4f} Nm with `interpolate` ([7]), "
                    f"{_get(pairs, scen, 'abrupt', 'max_dtau'):.4f} Nm abrupt")
            if i > 10 * c:
                line += ("; `interpolate` blends the old and the new stack solved with the torque "
                         "limits as hard rows, and passes on the jumps of their own solutions "
                         "where a limit binds (the paper's method pulls its blended tasks towards "
                         "references with the limits widened by 1/(1-β): docs/transitions.md, "
                         "\"Torque limits in the reference cascades\"; figure below)")
            lines.append(line)
        pv = {n: _get(pairs, scen, n, "priority_violation")
              for n in ("continuous", "jarquin", "weighted", "idv", "interpolate")}
        if math.isfinite(pv["continuous"]) and any(
                math.isfinite(pv[n]) for n in ("jarquin", "weighted")):
            others = ", ".join(f"{v:.1e} with `{n}`" for n, v in pv.items()
                               if n != "continuous" and math.isfinite(v))
            lines.append(f"- {scen}: priority violation of the kept tasks {pv['continuous']:.1e} "
                         f"with the paper's method, {others} (m/s², rad/s²)")
    worst = max((_get(pairs, p.scenario, "continuous", "max_dtau") for p in pairs), default=float("nan"))
    if math.isfinite(worst):
        lines.append(f"- the paper's method: largest torque step per tick {worst:.4f} Nm over these "
                     f"scenarios ({'within' if worst <= 0.1 else 'above'} the target of 0.1 Nm)")
    return lines


def run_strategies(scenarios: list[str], out: Path, workers: int,
                   strategies: Iterable[str] | None = None, record: bool = False,
                   sets: Iterable[str] = ()) -> list[Pair]:
    """Validate, run and write ``strategies.csv``, ``strategies.md`` and ``strategies.png``."""
    from hqp_bench.io.files import check_output_dir, write_text_atomic
    from hqp_bench.transition.strategies import STRATEGIES

    check_output_dir(out)
    pairs = pairs_of(scenarios, strategies or STRATEGIES, sets)
    run_pairs(pairs, workers, out / "runs" if record else None)
    write_text_atomic(out / "strategies.csv", csv_text(pairs))
    write_text_atomic(out / "strategies.md", markdown_table(pairs) + "\n")
    figure(pairs, out / "strategies.png")
    if record:
        dtau_figure(pairs, out / "runs", out / "strategies_dtau.png")
    return pairs


__all__ = ["COLUMNS", "Pair", "csv_text", "default_scenarios", "markdown_table", "run_strategies"]
