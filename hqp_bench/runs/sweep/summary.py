"""``DIR/summary.md`` and its figure of the chosen metric(s) over the campaign.

The figure's shape follows the campaign: a line plot over the one grid key (mean over seeds
and draws, with their min-max band), a heat map over two grid keys (mean), and a histogram for
a campaign without a grid (random draws and seeds only) or with more than two grid keys. A
``max_dtau`` axis has a second axis in Nm/s (torque rate = Δτ per tick / dt), and the other way
round for ``max_torque_rate``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

DT = 0.0005  # s, the plant's tick (2 kHz); the rows' ticks/duration give the same

_LABELS = {
    "max_dtau": "max |Δτ| per tick (Nm)",
    "max_torque_rate": "max torque rate (Nm/s)",
    "max_ee_deviation": "peak EE deviation (m)",
    "solver_failures": "fallback ticks",
}
_TWIN = {"max_dtau": ("torque rate (Nm/s)", 1.0 / DT), "max_torque_rate": ("Nm per tick", DT)}


def _num(x: Any) -> float:
    if isinstance(x, bool):
        return float(x)
    return float(x) if isinstance(x, (int, float)) else math.nan


def _axis_values(rows: list[dict], key: str) -> tuple[list, bool]:
    vals: list = []
    for r in rows:
        v = r.get(key)
        v = tuple(v) if isinstance(v, list) else v
        if v not in vals:
            vals.append(v)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
    return (sorted(vals) if numeric else vals), numeric


def cell_text_color(rgba) -> str:
    """Black on a light heat-map cell (viridis' yellow end), white on a dark one: by the cell
    colour's relative luminance (sRGB weights)."""
    r, g, b = rgba[:3]
    return "k" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.45 else "w"


def figure_kind(grid_keys: list[str]) -> str:
    return {1: "line", 2: "heatmap"}.get(len(grid_keys), "histogram")


def plot(path: Path, rows: list[dict], grid_keys: list[str], metrics: list[str], log_x: bool = False,
         reference: float | None = None, reference_label: str = "", title: str = "",
         log_y: bool = False) -> str:
    """Draw the figure into ``path`` (PNG); returns its kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kind = figure_kind(grid_keys)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics) + (1.2 if kind == "heatmap" else 0), 3.8),
                             squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        label = _LABELS.get(metric, metric)
        if kind == "line":
            key = grid_keys[0]
            xs, numeric = _axis_values(rows, key)
            groups: dict = defaultdict(list)
            for r in rows:
                v = r.get(key)
                groups[tuple(v) if isinstance(v, list) else v].append(_num(r.get(metric)))
            pos = xs if numeric else list(range(len(xs)))
            ys = [np.array(groups[x], float) for x in xs]
            mean = [np.nanmean(y) if np.isfinite(y).any() else np.nan for y in ys]
            lo = [np.nanmin(y) if np.isfinite(y).any() else np.nan for y in ys]
            hi = [np.nanmax(y) if np.isfinite(y).any() else np.nan for y in ys]
            ax.plot(pos, mean, "o-", color="C0", label=metric + (" (mean)" if any(len(y) > 1 for y in ys) else ""))
            if any(len(y) > 1 for y in ys):
                ax.fill_between(pos, lo, hi, color="C0", alpha=0.2, label="min-max")
            if not numeric:
                ax.set_xticks(pos, [str(x) for x in xs], rotation=30)
            if log_x and numeric:
                ax.set_xscale("log")
            if log_y:
                ax.set_yscale("log")
            ax.set_xlabel(key)
            ax.set_ylabel(label)
        elif kind == "heatmap":
            kx, ky = grid_keys[1], grid_keys[0]
            xs, _ = _axis_values(rows, kx)
            ys, _ = _axis_values(rows, ky)
            grid = np.full((len(ys), len(xs)), np.nan)
            acc: dict = defaultdict(list)
            for r in rows:
                vx, vy = r.get(kx), r.get(ky)
                acc[(tuple(vx) if isinstance(vx, list) else vx, tuple(vy) if isinstance(vy, list) else vy)].append(
                    _num(r.get(metric)))
            for (vx, vy), vals in acc.items():
                a = np.array(vals, float)
                if np.isfinite(a).any():
                    grid[ys.index(vy), xs.index(vx)] = np.nanmean(a)
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [str(x) for x in xs], rotation=30)
            ax.set_yticks(range(len(ys)), [str(y) for y in ys])
            ax.set_xlabel(kx)
            ax.set_ylabel(ky)
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if np.isfinite(grid[i, j]):
                        ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=8,
                                color=cell_text_color(im.cmap(im.norm(grid[i, j]))))
            fig.colorbar(im, ax=ax, label=label)
        else:
            vals = np.array([_num(r.get(metric)) for r in rows], float)
            vals = vals[np.isfinite(vals)]
            if vals.size:
                ints = np.all(vals == np.round(vals))
                bins = (np.arange(vals.min() - 0.5, vals.max() + 1.5) if ints and vals.max() - vals.min() < 60
                        else min(30, max(5, vals.size // 3)))
                ax.hist(vals, bins=bins, color="C0", edgecolor="k", alpha=0.8)
            if vals.size and np.all(vals == np.round(vals)):
                from matplotlib.ticker import MaxNLocator

                if vals.max() - vals.min() < 12:
                    ax.set_xticks(np.arange(vals.min(), vals.max() + 1))
                else:
                    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlabel(label)
            ax.set_ylabel(f"variants (of {len(rows)})")
        if reference is not None and metric == metrics[0]:
            if kind == "line":
                ax.axhline(reference, color="C3", ls="--", label=reference_label or f"{reference:g}")
            elif kind == "histogram":
                ax.axvline(reference, color="C3", ls="--", label=reference_label or f"{reference:g}")
        if kind == "line" and metric in _TWIN:
            name, k = _TWIN[metric]
            ax.secondary_yaxis("right", functions=(lambda y, k=k: y * k, lambda y, k=k: y / k)).set_ylabel(name)
        if kind != "heatmap" and ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return kind


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def write_summary(out: Path, campaign: dict, columns: list[str], rows: list[dict], grid_keys: list[str],
                  keys: list[str], plot_spec, n_variants: int, command: str, wall: float | None,
                  interrupted: bool) -> None:
    """``summary.md``: what ran, the counts, the figure and a table (grid) or statistics."""
    metrics = [m for m in plot_spec.metrics]
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "fallback", "failed")}
    fig_name = "figure.png"
    name = Path(campaign["source"]).stem if campaign["source"] else Path(campaign["scenario"]).stem
    title = f"{name} ({Path(campaign['scenario']).stem}, {len(rows)} variants): {', '.join(metrics)}"
    kind = plot(out / fig_name, rows, grid_keys, metrics, plot_spec.log_x, plot_spec.reference,
                plot_spec.reference_label, title, plot_spec.log_y) if rows else None
    lines = [f"# Campaign: {name}", ""]
    if campaign.get("description"):
        lines += [" ".join(str(campaign["description"]).split()), ""]
    lines += [f"- command: `{command}`",
              f"- scenario: `{campaign['scenario']}`" + (f" (sweep file `{campaign['source']}`)" if campaign["source"] else ""),
              f"- set: {', '.join(f'`{s}`' for s in campaign['set']) or '–'}",
              f"- grid: {', '.join(f'`{k}` = {v}' for k, v in campaign['grid'].items()) or '–'}",
              f"- random: {', '.join(f'`{k}` ~ {d}' for k, d in campaign['random'].items()) or '–'}"
              + (f" (random_seed {campaign['random_seed']})" if campaign["random"] else ""),
              f"- seeds: {campaign['seeds'] if campaign['seeds'] is not None else '– (the scenario’s plant.seed)'}",
              f"- variants: {len(rows)} of {n_variants} done"
              + (" (interrupted: rerun the same command to resume)" if interrupted else "")
              + f"; ok {counts['ok']}, fallback {counts['fallback']}, failed {counts['failed']}"
              + (f"; {wall:.1f} s wall clock" if wall is not None else ""),
              ""]
    if kind:
        lines += [f"![{', '.join(metrics)}]({fig_name})", "", f"*{kind} of {', '.join(metrics)}*", ""]
    if grid_keys and len(rows) <= 200:
        show = ["variant", *keys, "seed", "status", *[m for m in metrics if m in columns]]
        lines += ["| " + " | ".join(show) + " |", "|" + "---|" * len(show)]
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in show) + " |")
        lines.append("")
    stats = [m for m in metrics if m in columns]
    if stats and rows:
        lines += ["| metric | min | median | mean | max | values |", "|---|---|---|---|---|---|"]
        for m in stats:
            a = np.array([_num(r.get(m)) for r in rows], float)
            a = a[np.isfinite(a)]
            if a.size:
                lines.append(f"| {m} | {a.min():.4g} | {np.median(a):.4g} | {a.mean():.4g} | {a.max():.4g} | {a.size} |")
            else:
                lines.append(f"| {m} | – | – | – | – | 0 |")
        lines.append("")
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        lines += ["## Failed variants", ""]
        lines += [f"- {r['variant']}: {r.get('error', '')}" + (f" (recording `{r['recording']}`)" if r.get("recording") else "")
                  for r in failed[:50]]
        lines.append("")
    lines += ["All rows: `results.csv`, `results.json`.", ""]
    tmp = out / "summary.md.tmp"
    tmp.write_text("\n".join(lines), encoding="utf-8")
    tmp.replace(out / "summary.md")
