"""The paper's experiments, their summary table and figures (what ``make run`` produces)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from hqp_bench.runs.metrics import RunMetrics, distance_cm, host_note

# (label, scenario, abrupt, overrides): the runs of `make run`
EXPERIMENTS: list[tuple[str, str, bool, list[str]]] = [
    ("joint_limit", "joint_limit", False, []),
    ("joint_limit-abrupt", "joint_limit", True, []),
    ("singularity", "singularity", False, []),
    ("singularity-abrupt", "singularity", True, []),
    ("singularity-nohandling", "singularity", False, ["avoidance.singularity.enabled=false"]),
    ("obstacle", "obstacle", False, []),
    ("obstacle-abrupt", "obstacle", True, []),
    ("obstacle-noavoid", "obstacle", False, ["avoidance.obstacles.enabled=false"]),
    ("swap3", "swap3", False, []),
    ("swap3-abrupt", "swap3", True, []),
]



def experiments_on(robot: str = "panda") -> list[tuple[str, str, bool, list[str]]]:
    """:data:`EXPERIMENTS` on ``robot``: the Panda's are the paper's scenarios; another arm's
    are its shipped variants ``scenarios/<robot>/<scenario>.yaml`` (same labels, so the summary
    reads them alike)."""
    if robot == "panda":
        return list(EXPERIMENTS)
    return [(label, f"{robot}/{scen}", abrupt, list(ov)) for label, scen, abrupt, ov in EXPERIMENTS]


# The paper's own figures (Kim et al. 2019, Sec. V), quoted for comparison only.
PAPER = {
    "joint_limit": "max \\|q1\\| 9.1° with transition",
    "joint_limit-abrupt": "max \\|q1\\| 7.2° without (vibration)",
    "singularity": "T1,s removed continuously as w falls; the EE does not track the desired "
                   "trajectory in the singular direction (Fig. 8b; no numbers given)",
    "singularity-nohandling": "the robot \"may become unstable\" near the singularity (no run shown)",
    "obstacle": "distance to link 3 always > 16 cm",
    "obstacle-noavoid": "link 3 collides with the obstacle (Fig. 9a)",
    "swap3": "controller 0.37 ± 0.13 ms (C++, qpOASES, i7 4.2 GHz)",
    "swap3-abrupt": "plain 3-task HQP 0.23 ± 0.14 ms; the real robot powered off "
                    "(\"due to large command torques\")",
}


def direction_reversals(x: np.ndarray, tol: float = 1e-3) -> int:
    """How often a signal changes direction, moves smaller than ``tol`` ignored (β chatter)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    count, direction = 0, 0
    if x.size == 0:
        return 0
    ref = float(x[0])
    for v in x[1:]:
        if abs(v - ref) >= tol:
            d = 1 if v > ref else -1
            count += direction != 0 and d != direction
            direction, ref = d, float(v)
    return count


def _f(x: float, fmt: str) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def run_flag(m: RunMetrics) -> str:
    """What makes a run's figures partial: ``truncated`` (the file was cut or not finished),
    ``interrupted`` (Ctrl-C / SIGTERM), ``failed`` (it stopped on an error); '' for a whole run."""
    err = m.error or ""
    if "truncated" in err or "not finished" in err:
        return "truncated"
    if m.interrupted:
        return "interrupted"
    return "failed" if err else ""


def soft_limited_q1(trace) -> bool:
    """Whether a run soft-limits joint 1 (its recording's ``meta["soft_limits"]``): where the
    paper's max |q1| (Fig. 7b) means something; elsewhere it is just where the arm started."""
    try:
        return bool(np.isfinite(float(trace.meta["soft_limits"]["q_min"][0])))
    except (KeyError, TypeError, ValueError, IndexError):
        return False


def metrics_table(rows: dict[str, RunMetrics], paper: dict[str, str] | None = None,
                  q1_limited: set[str] | None = None) -> str:
    """A markdown table, one run per row. ``q1_limited``: the runs whose max |q1| is shown
    (those that soft-limit joint 1, :func:`soft_limited_q1`); None: every run's. The host
    column is the probe (µs per Panda ``mj_step``) and load average just before each run, to
    read the controller's timings against."""
    head = ["run", "max Δτ/tick (Nm)", "max dτ/dt (Nm/s)", "peak \\|τ\\| (Nm)", "tracking RMS",
            "min dist (cm)", "min manip.", "max \\|q1\\| (°)", "past soft limit (°)",
            "QP/tick mean (max)", "ctrl mean ± std / p99 (ms)", "host probe (µs) / load",
            "deadline missed", "fallback ticks", "dτ/dt / limit", "drives"]
    if paper:
        head.append("paper")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, m in rows.items():
        flag = run_flag(m)  # a table must not pass a partial or failed run off as a whole one
        shown = f"{label} [{flag}]" if flag else label
        rms = ", ".join(f"{k} {v:.3g}" for k, v in m.tracking_rms.items()
                        if not k.endswith(":singular") and k not in ("joint_limits", "obstacles"))
        cells = [
            shown, _f(m.max_dtau, ".4f"), _f(max(m.max_torque_rate_per_joint, default=0.0), ".1f"),
            _f(max(m.peak_torque_per_joint, default=0.0), ".1f"), rms or "–",
            _f(_no_negative_zero(m.min_obstacle_distance * 100, 1), ".1f"),
            _f(m.min_manipulability, ".4f"),
            _f(m.max_abs_q_deg[0] if m.max_abs_q_deg and (q1_limited is None or label in q1_limited)
               else float("nan"), ".2f"),
            _f(max(m.max_joint_excursion_deg, default=0.0), ".2f"),
            f"{m.qp_per_tick_mean:.2f} ({m.qp_per_tick_max})",
            f"{m.tick_mean_s * 1e3:.3f} ± {_f(m.tick_std_s * 1e3, '.3f')} / {m.tick_p99_s * 1e3:.3f}",
            f"{_f(m.host_probe_us, '.1f')} / {_f(m.host_loadavg_1min, '.1f')}",
            f"{m.deadline_miss_share * 100:.2f} %", str(m.solver_failures),
            _f(m.torque_rate_fraction * 100, ".1f") + (" %" if math.isfinite(
                m.torque_rate_fraction) else ""),
            drives_cell(m),
        ]
        if paper:
            cells.append(paper.get(label, ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rate_note(m: RunMetrics) -> str:
    """``largest dτ/dt 0.8 % of the limit``, or the rate itself for drives without a limit."""
    if math.isfinite(m.torque_rate_fraction):
        return f"largest dτ/dt {m.torque_rate_fraction * 100:.1f} % of the limit"
    return (f"largest dτ/dt {max(m.max_torque_rate_per_joint, default=0.0):,.0f} Nm/s; no "
            "torque-rate limit in the profile")


def drives_cell(m: RunMetrics) -> str:
    """``no reflex``, or ``powered off at 6.0005 s: torque_rate joint4 71954 > 1000 Nm/s``."""
    rx = m.reflex
    if rx is None:
        return "no reflex"
    return (f"**powered off** at {m.powered_off_at:.4f} s: {rx['kind']} {rx['joint']} "
            f"{rx['value']:.4g} > {rx['limit']:.4g} {rx['unit']}")


def transition_windows(events, t_end: float) -> list[tuple[float, float]]:
    """(start, end) of every stack transition of ``events`` (transition_start ..
    transition_end; one without its end runs to ``t_end``). An abrupt switch is a zero-length
    window at its time."""
    out, start = [], None
    for ev in events:
        if ev.kind == "transition_start" and start is None:
            start = float(ev.t)
        elif ev.kind == "transition_end" and start is not None:
            out.append((start, float(ev.t)))
            start = None
    if start is not None:
        out.append((start, t_end))
    return out


def _no_negative_zero(x: float, digits: int) -> float:
    """``x``, or 0.0 where it would print as ``-0.0`` at ``digits`` decimals."""
    return 0.0 if x < 0 and round(x, digits) == 0 else x


def _figures(results: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []

    def save(fig, name, rect=None):
        p = out / name
        fig.tight_layout(rect=rect)
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    if "joint_limit" in results and "joint_limit-abrupt" in results:
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for key, style in (("joint_limit", "-"), ("joint_limit-abrupt", "--")):
            tr = results[key].trace
            ax[0].plot(tr.t, np.degrees(tr.q[:, 0]), style, label=key)
            ax[1].plot(tr.t, tr.tau[:, 0], style, label=key)
        sl = results["joint_limit"].trace.meta.get("soft_limits")
        if sl:
            for v in (sl["q_min"][0], sl["q_max"][0]):
                ax[0].axhline(np.degrees(v), color="k", lw=0.8, ls=":")
        ax[0].set_ylabel("joint 1 (°)")
        ax[1].set_ylabel("τ1 (Nm)")
        ax[1].set_xlabel("t (s)")
        ax[0].legend()
        ax[0].set_title("Fig. 7b: joint-limit avoidance, with and without transition")
        save(fig, "fig7b_joint_limit.png")
    if "singularity" in results:
        tr = results["singularity"].trace
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax[0].plot(tr.t, tr.ee_target[:, 0], "k--", label="desired x")
        ax[0].plot(tr.t, tr.ee_pos[:, 0], label="actual x (with handling)")
        if "singularity-nohandling" in results:
            tn = results["singularity-nohandling"].trace
            ax[0].plot(tn.t, tn.ee_pos[:, 0], alpha=0.6, label="actual x (without)")
        ax[0].set_ylabel("EE x (m)")
        ax[0].legend(fontsize=8)
        ax[1].plot(tr.t, tr.column("ee:singular"), label="β singular rows")
        ax[1].plot(tr.t, tr.manipulability / max(np.nanmax(tr.manipulability), 1e-12),
                   alpha=0.7, label="manipulability (normalised)")
        ax[1].set_xlabel("t (s)")
        ax[1].legend(fontsize=8)
        ax[0].set_title("Fig. 8b: singularity avoidance, tracking and activation")
        save(fig, "fig8b_singularity.png")
    if "obstacle" in results:
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for key, style in (("obstacle", "-"), ("obstacle-abrupt", "--"), ("obstacle-noavoid", ":")):
            if key in results:
                tr = results[key].trace
                ax[0].plot(tr.t, tr.min_obstacle_distance * 100, style, label=key)
        ax[0].axhline(15, color="k", lw=0.8, ls=":", label="d_ref 15 cm")
        ax[0].set_ylabel("min distance (cm)")
        ax[0].legend(fontsize=8)
        for key, style in (("obstacle", "-"), ("obstacle-abrupt", "--")):  # noavoid has none
            if key in results and "obstacles" in results[key].trace.task_names:
                tr = results[key].trace
                ax[1].plot(tr.t, tr.column("obstacles"), style, label=f"{key}: activation "
                           "(max over pairs)")
        ax[1].set_ylabel("activation β")
        ax[1].set_xlabel("t (s)")
        ax[1].legend(fontsize=8)
        ax[0].set_title("Fig. 9c: obstacle distance and activation")
        save(fig, "fig9c_obstacle.png")
    if "swap3" in results and "swap3-abrupt" in results:
        # one y scale for both panels (the abrupt steps are read against the continuous run),
        # the transition windows shaded, the legend outside the data
        fig, ax = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True, sharey=True)
        for a, key in zip(ax, ("swap3", "swap3-abrupt")):
            tr = results[key].trace
            for t0, t1 in transition_windows(tr.events, float(tr.t[-1]) if tr.n_ticks else 0.0):
                if t1 - t0 > 2 * tr.dt:
                    a.axvspan(t0, t1, color="0.85", lw=0, zorder=0)
                else:  # an abrupt switch: a line at its tick
                    a.axvline(t0, color="0.6", lw=1.0, zorder=0)
            for j in range(tr.tau.shape[1]):
                a.plot(tr.t, tr.tau[:, j], lw=0.9, label=f"τ{j + 1}")
            a.set_ylabel(f"{key} τ (Nm)")
        handles, labels = ax[0].get_legend_handles_labels()
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.85", label="transition"))
        fig.legend(handles, labels + ["transition"], ncol=8, fontsize=7, loc="upper center",
                   bbox_to_anchor=(0.5, 0.965), frameon=False)
        ax[1].set_xlabel("t (s)")
        fig.suptitle("Fig. 10b: command torque during the three-task swaps (grey: "
                     "transitions; a line: an abrupt switch)", y=0.995, fontsize=10)
        save(fig, "fig10b_swap3.png", rect=(0, 0, 1, 0.94))
    from hqp_bench.runs.paper_figures import activation_figures

    activation_figures(results, plt, save)
    return paths


def run_experiments(out: Path = Path("logs"), quiet: bool = False,
                    experiments=EXPERIMENTS, strategy_scenarios: list[str] | None = None,
                    strategy_sets: list[str] | tuple = (), band_sets: list[str] | tuple = ()) -> int:
    """Run every experiment, record it, then every transition strategy on every scenario
    (``strategy_scenarios``, default :func:`~hqp_bench.runs.strategies.default_scenarios`, with
    the overrides ``strategy_sets``) into ``out/strategies`` and the singularity band campaign
    (:mod:`~hqp_bench.runs.band_sweep`, with ``band_sets``) into ``out/band``; write
    ``summary.md`` and the figures into ``out``."""
    from hqp_bench.runs.runner import run_scenario, summary_line

    from hqp_bench.io.files import check_output_dir, write_text_atomic

    check_output_dir(out)  # before the first run, not after it
    results = {}
    for label, scen, abrupt, overrides in experiments:
        base = scen.rsplit("/", 1)[-1]  # (an arm's variant: iiwa14/swap3)
        suffix = label.removeprefix(base).removeprefix("-abrupt") if not abrupt else ""
        res = run_scenario(scen, overrides=overrides, abrupt=abrupt, out=out, quiet=quiet,
                           label=label, suffix=suffix)
        results[label] = res
        print(summary_line(res), flush=True)
        if res.trace.interrupted:  # Ctrl-C / SIGTERM stops the batch, not only this run
            done = [k for k, r in results.items() if not r.trace.interrupted]
            print(f"{label}: interrupted; recordings kept in {out} ({len(done)} complete: "
                  f"{', '.join(done) or 'none'}; {res.path.name if res.path else label} up to the interruption); "
                  "summary.md and the figures are not written for a partial batch",
                  file=sys.stderr)
            raise KeyboardInterrupt
    figs = _figures(results, out)
    from hqp_bench.runs.sweep.engines import default_workers
    from hqp_bench.runs import strategies as strat_mod

    print("strategies: every transition strategy on every scenario ...", flush=True)
    pairs = strat_mod.run_strategies(strategy_scenarios or strat_mod.default_scenarios(),
                                     out / "strategies", default_workers(), record=True,
                                     sets=strategy_sets)
    from hqp_bench.runs import band_sweep

    print("singularity band: the activation band moved (a campaign) ...", flush=True)
    bands = band_sweep.run_band_sweep(out / "band", default_workers(), band_sets)
    band_fig = band_sweep.band_figure(bands, out / "singularity_band.png")
    text = summary_markdown(results, figs, pairs,
                            band_sweep.band_section(bands, band_fig.name if band_fig else None))
    write_text_atomic(out / "summary.md", text)
    print(f"summary: {out / 'summary.md'}; figures: {', '.join(str(p) for p in figs)}")
    failed = [k for k, r in results.items() if r.trace.error]
    if failed:
        print(f"runs with errors: {failed}", file=sys.stderr)
        return 1
    return 0


def summary_markdown(results: dict, figs: list[Path], pairs: list | None = None,
                     band_lines: list[str] | None = None) -> str:
    rows = {k: r.metrics for k, r in results.items()}
    robot = next((r.trace.meta.get("robot") for r in results.values()), None)
    on = f" on the {robot}" if robot not in (None, "panda") else ""
    lines = [f"# hqp-bench: the paper's experiments{on}", "",
             "Every number below is measured from this run's recordings; the `paper` column "
             "quotes Kim et al. 2019 for comparison. max \\|q1\\| is shown for the runs that "
             "soft-limit joint 1 (elsewhere it is where the arm started); the host column is "
             "the host probe (µs per Panda mj_step, the host's speed) and the 1-minute load "
             "average just before each run: controller times go up with them on a shared "
             "host. The drives check the robot's published limits (Panda: 1,000 Nm/s torque "
             "rate, 2.175-2.61 rad/s; the iiwa14: KUKA's 75-135 °/s, no published torque-rate "
             "limit, so no torque-rate reflex) and power the arm off on a violation, as the real robot "
             "does; in a run that powered off, the columns of commanded torque include what the "
             "controller asked for after the trip (the drives applied nothing, the arm was "
             "braked), and `dτ/dt / limit` is the largest rate up to the trip.", "",
             metrics_table(rows, PAPER, {k for k, r in results.items()
                                         if soft_limited_q1(r.trace)}), ""]
    # headline comparisons
    def ratio(a, b):
        return rows[b].max_dtau / rows[a].max_dtau if rows[a].max_dtau > 0 else float("inf")

    lines.append("## With and without transition")
    lines.append("")
    for base in ("joint_limit", "singularity", "obstacle", "swap3"):
        if base in rows and f"{base}-abrupt" in rows:
            lines.append(f"- {base}: largest per-tick torque change {rows[base].max_dtau:.4f} Nm "
                         f"continuous vs {rows[base + '-abrupt'].max_dtau:.4f} Nm abrupt "
                         f"(ratio {ratio(base, base + '-abrupt'):.1f}); real-time factor "
                         f"{results[base].rtf:.2f} / {results[base + '-abrupt'].rtf:.2f}")
    for base in ("joint_limit", "singularity", "obstacle", "swap3"):
        if base in rows and f"{base}-abrupt" in rows:
            a, c = rows[base + "-abrupt"], rows[base]
            lines.append(f"- {base} drives: continuous {drives_cell(c)} ({rate_note(c)}); abrupt "
                         f"{drives_cell(a)} ({rate_note(a)})"
                         + ("; paper: without the transition the real robot powered off"
                            if base == "swap3" else ""))
    if "joint_limit" in rows:
        ab = rows.get("joint_limit-abrupt")
        braked = (f" (powered off at {ab.powered_off_at:.3f} s, braked from then on)"
                  if ab is not None and ab.powered_off_at is not None else "")
        lines.append(f"- joint_limit: max |q1| {rows['joint_limit'].max_abs_q_deg[0]:.2f}° "
                     f"continuous, {rows['joint_limit-abrupt'].max_abs_q_deg[0]:.2f}° abrupt"
                     f"{braked} (paper 9.1° / 7.2°), soft limit ±10°")
    if "singularity" in rows:
        tr = results["singularity"].trace
        beta = tr.column("ee:singular")
        peak = max(rows["singularity"].peak_torque_per_joint, default=float("nan"))
        err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
        rev = direction_reversals(beta)
        line = (f"- singularity: β of the singular row down to {np.nanmin(beta):.2f}, "
                f"{rev} direction reversal{'s' * (rev != 1)} (moves < 1e-3 ignored), largest "
                f"EE error {np.nanmax(err) * 1e3:.0f} mm, peak |τ| "
                f"{peak:.1f} Nm, min w {rows['singularity'].min_manipulability:.4f}")
        if "singularity-nohandling" in rows:
            tn = results["singularity-nohandling"].trace
            en = np.linalg.norm(tn.ee_pos - tn.ee_target, axis=1)
            line += (f"; without the handling: largest EE error {np.nanmax(en) * 1e3:.0f} mm, "
                     f"{rows['singularity-nohandling'].max_dtau:.0f} Nm per tick, min w "
                     f"{rows['singularity-nohandling'].min_manipulability:.4f}")
        lines.append(line + " (paper, Fig. 8b: \"the position of the end-effector does not "
                     "track the desired trajectory for T1 in the singular direction\"; no numbers)")
    if "obstacle" in rows:
        tr = results["obstacle"].trace
        err = np.linalg.norm(tr.ee_pos - tr.ee_target, axis=1)
        moved = np.degrees(np.abs(tr.q - tr.q[0]).max()) if tr.n_ticks else float("nan")
        without = rows.get('obstacle-noavoid', rows['obstacle']).min_obstacle_distance
        lines.append(f"- obstacle: min distance {distance_cm(rows['obstacle'].min_obstacle_distance)} "
                     f"with avoidance (paper: link 3 > 16 cm, d_ref 15 cm), "
                     f"{distance_cm(without)} "
                     f"without (paper: a collision); final EE error {err[-1] * 1e3:.2f} mm, largest "
                     f"joint excursion {moved:.1f}° from the start")
    if "swap3" in rows:
        sw, ab = rows['swap3'], rows['swap3-abrupt']
        lines.append(f"- swap3: controller {sw.tick_mean_s * 1e3:.3f} ± {sw.tick_std_s * 1e3:.3f} ms "
                     f"(mean ± std; p99 {sw.tick_p99_s * 1e3:.3f}){host_note(sw)} with "
                     f"transitions vs {ab.tick_mean_s * 1e3:.3f} ± {ab.tick_std_s * 1e3:.3f} ms abrupt"
                     f"{host_note(ab)} (paper: 0.37 ± 0.13 ms during the scenario vs "
                     "0.23 ± 0.14 ms for the original HQP with 3 tasks)")
    lines += ["", "## Per joint", "",
              "Largest per-tick torque change (Nm) / largest torque rate (Nm/s) / peak |τ| (Nm):", ""]
    n = len(next(iter(rows.values())).max_dtau_per_joint) if rows else 0
    lines.append("| run | " + " | ".join(f"joint{j + 1}" for j in range(n)) + " |")
    lines.append("|" + "---|" * (n + 1))
    for label, m in rows.items():
        cells = [f"{d:.4f} / {r:.0f} / {p:.1f}" for d, r, p in zip(
            m.max_dtau_per_joint, m.max_torque_rate_per_joint, m.peak_torque_per_joint)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if band_lines:
        lines += band_lines
    if pairs is not None:
        lines += strategies_section(pairs)
    lines += ["", "## Figures", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figs]
    return "\n".join(lines) + "\n"


def strategies_section(pairs: list) -> list[str]:
    """The summary's section on the transition strategies (``strategies/`` beside it)."""
    from hqp_bench.runs.strategies import findings, markdown_table

    lines = ["", "## Transition strategies side by side", "",
             "Every registered strategy on every scenario (`hqp-bench strategies`; "
             "`strategies/strategies.csv`). `interpolate` is ref. [7], `idv` [8], `jarquin` [9] "
             "of the paper; priority violation: the largest departure of a kept task from what "
             "the strict hierarchy gives it (docs/transitions.md).", ""]
    lines += findings(pairs)
    lines += ["", markdown_table(pairs), "", "![strategies](strategies/strategies.png)"]
    lines.append("![strategies_dtau](strategies/strategies_dtau.png)")
    return lines
