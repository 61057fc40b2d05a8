"""The singularity band campaign of ``make run``'s summary: the shipped singularity run with the
manipulability band ``[w_low, w_high]`` of its activation moved (docs/avoidance.md, "Keeping the
activation smooth").

Each band is one variant of the campaign engine (:mod:`hqp_bench.runs.sweep.engines`, in
parallel), recorded, so that the β of the singular rows can be read back: how often it changes
direction, the largest torque step, the smallest manipulability. The paper gives no band; the
authors' code used 0.005-0.02, the shipped scenario 0.01-0.05. The drives' reflexes are off
(``REFLEXES_OFF``): the campaign measures the activation, not whether the arm would trip.
"""

from __future__ import annotations

from pathlib import Path

#: (w_low, w_high) of the campaign: the authors' code's, a narrow one and the shipped one
BANDS: tuple[tuple[float, float], ...] = ((0.005, 0.02), (0.01, 0.03), (0.01, 0.05))
SCENARIO = "singularity"
SINGULAR = "ee:singular"  # the trace's column of the singular rows' β


def band_path(out: Path, band: tuple[float, float]) -> Path:
    return Path(out) / f"singularity-w{band[0]:g}-{band[1]:g}.mcap"


def run_band_sweep(out: Path, workers: int, sets: list[str] | tuple = (),
                   bands: tuple[tuple[float, float], ...] = BANDS) -> list[dict]:
    """Run every band (``sets``: overrides for every run), recorded into ``out``; one dict per
    band: ``band``, ``status``, ``reversals``, ``min_beta``, ``max_dtau``, ``peak_torque``,
    ``min_manipulability``, ``path``."""
    import numpy as np

    from hqp_bench.io.files import check_output_dir
    from hqp_bench.io.record import load
    from hqp_bench.runs.report import direction_reversals
    from hqp_bench.runs.sweep.engines import processes
    from hqp_bench.runs.sweep.spec import Variant, scenario_hash
    from hqp_bench.runs.sweep.worker import make_task
    from hqp_bench.scenario.drives import REFLEXES_OFF
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    out = Path(out)
    check_output_dir(out)
    path = resolve_scenario(SCENARIO)
    tasks, by_hash = [], {}
    for i, band in enumerate(bands):
        # the reflexes off: the authors' band lets joint 4 pass its velocity limit at 4.077 s
        # (as without the handling) and the run would end there, before its β reversals
        overrides = [REFLEXES_OFF] + list(sets) + [f"avoidance.singularity.w_low={band[0]}",
                                  f"avoidance.singularity.w_high={band[1]}"]
        sc = load_scenario(path, overrides)
        v = Variant(i, f"w{band[0]:g}-{band[1]:g}", {"band": band}, None, overrides, sc,
                    scenario_hash(sc))
        tasks.append(make_task(v, str(band_path(out, band)), "all",
                               f"hqp-bench experiments (singularity band {v.id})"))
        by_hash[v.hash] = band
    rows = {}
    for row in processes(tasks, workers):
        if row.get("interrupted"):
            raise KeyboardInterrupt
        rows[by_hash[row["hash"]]] = row
    result = []
    for band in bands:
        row = rows[band]
        entry = {"band": band, "status": row.get("status", ""), "max_dtau": row.get("max_dtau"),
                 "peak_torque": row.get("peak_torque"),
                 "min_manipulability": row.get("min_manipulability"),
                 "reversals": None, "min_beta": None, "path": band_path(out, band)}
        if entry["path"].is_file():
            tr = load(entry["path"])
            if SINGULAR in tr.task_names:
                beta = tr.column(SINGULAR)[:tr.n_ticks]
                entry["reversals"] = direction_reversals(beta)
                entry["min_beta"] = float(np.nanmin(beta)) if np.isfinite(beta).any() else None
        result.append(entry)
    return result


def band_figure(rows: list[dict], path: Path) -> Path | None:
    """β of the singular rows and the manipulability over time, one line per band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hqp_bench.io.record import load

    runs = [(r, load(r["path"])) for r in rows if Path(r["path"]).is_file()]
    if not runs:
        return None
    fig, ax = plt.subplots(2, 1, figsize=(7, 4.8), sharex=True)
    for r, tr in runs:
        label = f"w {r['band'][0]:g}-{r['band'][1]:g}"
        if SINGULAR in tr.task_names:
            ax[0].plot(tr.t, tr.column(SINGULAR), lw=0.8, label=label)
        ax[1].plot(tr.t, tr.manipulability, lw=0.8, label=label)
    ax[0].set_ylabel("β singular rows")
    ax[0].legend(fontsize=7)
    ax[1].set_ylabel("manipulability w")
    ax[1].set_xlabel("t (s)")
    ax[0].set_title("singularity: the activation band [w_low, w_high] moved (a campaign)",
                    fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def band_section(rows: list[dict], figure: str | None) -> list[str]:
    """The summary's lines: one table row per band."""

    def num(v, fmt):
        return "–" if v is None else format(float(v), fmt)

    lines = ["", "## Singularity band (a campaign)", "",
             "The shipped singularity run with the activation band of the singular rows moved "
             "(`avoidance.singularity.w_low` / `w_high`; the paper gives none, the authors' code "
             "0.005-0.02; docs/avoidance.md). β reversals: direction changes of the singular "
             "rows' β over the run, moves < 1e-3 ignored.", "",
             "| band w | status | β reversals | min β | max Δτ/tick (Nm) | peak \\|τ\\| (Nm) | min w |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['band'][0]:g}-{r['band'][1]:g} | {r['status']} | "
                     f"{'–' if r['reversals'] is None else r['reversals']} | "
                     f"{num(r['min_beta'], '.2f')} | {num(r['max_dtau'], '.4f')} | "
                     f"{num(r['peak_torque'], '.1f')} | {num(r['min_manipulability'], '.4f')} |")
    if figure:
        lines += ["", f"![singularity band]({figure})"]
    return lines


__all__ = ["BANDS", "band_figure", "band_section", "run_band_sweep"]
