"""The figures of ``hqp-bench bench --scaling`` (:mod:`hqp_bench.runs.scaling`): the fitted
exponents of time in n and in L (log-log least squares), the issue's solver targets, the text
table and the log-log plot.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def _slope(xs, ys) -> float:
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return float(np.polyfit(lx, ly, 1)[0])


def _joint_fit(pts: list[dict], stat: str = "tick_mean_s") -> tuple[float, float]:
    """log t = a + p log n + q log L by least squares; returns (p, q)."""
    X = np.column_stack([np.ones(len(pts)), [math.log(p["n"]) for p in pts],
                         [math.log(p["levels"]) for p in pts]])
    y = np.log([p[stat] for p in pts])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(coef[1]), float(coef[2])


def fits(points: list[dict], n_min: int = 14) -> dict:
    """Exponents per series (core, backend, kind): ``exponent_n`` from the joint fit over the
    points with n >= ``n_min`` (every L), ``exponent_levels`` from the joint fit over every
    point; ranges = the per-L slopes in n and the per-n slopes in L."""
    series: dict[tuple, list[dict]] = {}
    for p in points:
        if p["kind"] in ("equality", "inequality"):
            series.setdefault((p["core"], p["backend"], p["kind"]), []).append(p)
    out = []
    for (core, backend, kind), pts in series.items():
        big = [p for p in pts if p["n"] >= n_min]
        ns = sorted({p["n"] for p in big})
        Ls = sorted({p["levels"] for p in pts})
        if len(ns) < 2 or len(Ls) < 2:
            continue
        e_n, _ = _joint_fit(big)
        _, e_l = _joint_fit(pts)
        per_L = [_slope([p["n"] for p in big if p["levels"] == L],
                        [p["tick_mean_s"] for p in big if p["levels"] == L]) for L in Ls]
        per_n = [_slope([p["levels"] for p in pts if p["n"] == n],
                        [p["tick_mean_s"] for p in pts if p["n"] == n])
                 for n in sorted({p["n"] for p in pts})]
        fit = {"core": core, "backend": backend, "kind": kind, "exponent_n": e_n,
               "exponent_n_range": [min(per_L), max(per_L)], "exponent_levels": e_l,
               "exponent_levels_range": [min(per_n), max(per_n)], "n_min": n_min}
        if all("tick_p50_s" in p for p in pts):  # the median is robust to a busy machine
            fit["exponent_n_p50"] = _joint_fit(big, "tick_p50_s")[0]
            fit["exponent_levels_p50"] = _joint_fit(pts, "tick_p50_s")[1]
        out.append(fit)
    return out


def headline_core(cores: tuple[str, ...]) -> str:
    return "compiled" if "compiled" in cores else cores[0]


def _find(result: dict, **kw) -> dict | None:
    for p in result["scaling"]:
        if all(p[k] == v for k, v in kw.items()):
            return p
    return None


def targets(result: dict) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) of the issue's solver targets, from this run."""
    head = result["fit"]["core"]
    be = result["fit"]["backend"]
    out = []
    f = result["fit"]
    if "exponent_n" in f:
        r = f["exponent_n_range"]
        out.append(("exponent in n <= 3.2 (n >= 14)",
                    f"{f['exponent_n']:.2f} (per L {r[0]:.2f}..{r[1]:.2f})",
                    "met" if f["exponent_n"] <= 3.2 else "missed"))
        r = f["exponent_levels_range"]
        out.append(("exponent in L <= 1.2", f"{f['exponent_levels']:.2f} (per n {r[0]:.2f}..{r[1]:.2f})",
                    "met" if f["exponent_levels"] <= 1.2 else "missed"))
    p = _find(result, n=28, levels=5, kind="equality", core=head, backend=be)
    if p:
        label = "n = 28, 5 levels <= 0.5 ms" + ("" if head == "compiled" else f" ({head} core)")
        out.append((label, f"{p['tick_mean_s'] * 1e3:.3f} ms (p50 {p['tick_p50_s'] * 1e3:.3f})",
                    "met" if p["tick_mean_s"] <= 0.5e-3 else "missed"))
    p = _find(result, n=7, levels=12, kind="equality", core=head, backend=be)
    if p:
        out.append(("n = 7, 12 levels <= 0.1 ms",
                    f"{p['tick_mean_s'] * 1e3:.3f} ms (p50 {p['tick_p50_s'] * 1e3:.3f})",
                    "met" if p["tick_mean_s"] <= 0.1e-3 else "missed"))
    # issue 35: inequality hierarchies stay compiled at any size
    ineq = [q for q in result["scaling"] if q["core"] == head and q["backend"] == be
            and q["kind"] in ("inequality", "transition_inequality")]
    if ineq:
        worst = max(ineq, key=lambda q: q["backend_qp_per_solve"])
        out.append((f"inequality: backend QPs per solve 0 at every point ({head} core)",
                    f"0 at all {len(ineq)} points" if worst["backend_qp_per_solve"] == 0 else
                    f"at most {worst['backend_qp_per_solve']:.2f} (n = {worst['n']}, "
                    f"{worst['levels']} levels, {worst['kind']})",
                    "met" if worst["backend_qp_per_solve"] == 0 else "missed"))
    for n, limit in ((28, 1e-3), (56, 5e-3)):
        p = _find(result, n=n, levels=5, kind="inequality", core=head, backend=be)
        if p:
            out.append((f"inequality n = {n}, 5 levels <= {limit * 1e3:g} ms",
                        f"{p['tick_mean_s'] * 1e3:.3f} ms (p50 {p['tick_p50_s'] * 1e3:.3f})",
                        "met" if p["tick_mean_s"] <= limit else "missed"))
    fit = next((s for s in f.get("series", []) if s["core"] == head and s["backend"] == be
                and s["kind"] == "inequality"), None)
    if fit:
        r = fit["exponent_n_range"]
        out.append(("inequality exponent in n <= 3.2 (n >= 14)",
                    f"{fit['exponent_n']:.2f} (per L {r[0]:.2f}..{r[1]:.2f})",
                    "met" if fit["exponent_n"] <= 3.2 else "missed"))
    for nv in result.get("naive_cascade", []):
        p = _find(result, n=nv["n"], levels=nv["levels"], kind="equality", core=head,
                  backend="proxsuite")
        if p:
            out.append((f"equality n = {nv['n']}, {nv['levels']} levels faster than a naive "
                        "cascade of warm-started proxsuite QPs",
                        f"{p['tick_mean_s'] * 1e6:.0f} vs {nv['tick_mean_s'] * 1e6:.0f} µs "
                        f"({p['tick_mean_s'] / nv['tick_mean_s']:.2f}x; its level residuals "
                        f"within {nv.get('max_residual_vs_compiled', float('nan')):.1e})",
                        "met" if p["tick_mean_s"] < nv["tick_mean_s"] else "missed"))
    api = result.get("public_api") or {}
    if api:
        ratio = api["solve_prebuilt_s"] / api["kernel_call_s"]
        out.append((f"HierarchicalQP.solve (n = {api['n']}, {api['levels']} levels, torque limits) "
                    "<= 1.2x the kernel call",
                    f"{api['solve_prebuilt_s'] * 1e6:.1f} vs {api['kernel_call_s'] * 1e6:.1f} µs "
                    f"({ratio:.2f}x; with its arguments bound {api['kernel_bare_s'] * 1e6:.1f} µs, "
                    f"{api['solve_prebuilt_s'] / api['kernel_bare_s']:.2f}x; prebuilt Levels, fresh "
                    f"ones {api['solve_fresh_s'] * 1e6:.1f} µs)",
                    "met" if ratio <= 1.2 else "missed"))
    dq = result.get("daqp") or {}
    if dq.get("installed"):
        rows = dq["sets"]
        faster = all(r["ours_s"] < min(r["daqp_s"], r["daqp_weighted_s"]) for r in rows)
        out.append(("HierarchicalQP.solve faster than DAQP's hierarchical mode (same problems)",
                    "; ".join(f"{r['set']}: {r['ours_s'] * 1e6:.1f} vs {r['daqp_s'] * 1e6:.1f} / "
                              f"{r['daqp_weighted_s'] * 1e6:.1f} µs (weighted)" for r in rows),
                    "met" if faster else "missed"))
    a = _find(result, n=7, levels=3, kind="transition", core=head, backend=be)
    b = _find(result, n=7, levels=3, kind="equality", core=head, backend=be)
    pp = result.get("plain_program")
    if a and pp and head == "compiled" and pp["backend"] == be:
        # like for like: the plain cascade through the same tick program (a plain solve keeps
        # its tables; the tick program's rows are written through ProgramSolver)
        ratio = a["tick_mean_s"] / pp["tick_mean_s"]
        r50 = a["tick_p50_s"] / pp["tick_p50_s"]
        out.append(("transition tick (n = 7, 3 levels) <= 1.5x plain",
                    f"{ratio:.2f}x ({a['tick_mean_s'] * 1e6:.0f} / {pp['tick_mean_s'] * 1e6:.0f} "
                    f"µs; p50 {r50:.2f}x; the plain cascade through the same tick program"
                    + (f"; against HierarchicalQP.solve {a['tick_mean_s'] / b['tick_mean_s']:.2f}x"
                       if b else "") + ")",
                    "met" if ratio <= 1.5 else "missed"))
    elif a and b:
        ratio = a["tick_mean_s"] / b["tick_mean_s"]
        r50 = a["tick_p50_s"] / b["tick_p50_s"]
        out.append(("transition tick (n = 7, 3 levels) <= 1.5x plain",
                    f"{ratio:.2f}x ({a['tick_mean_s'] * 1e6:.0f} / {b['tick_mean_s'] * 1e6:.0f} µs;"
                    f" p50 {r50:.2f}x)",
                    "met" if ratio <= 1.5 else "missed"))
    return out


def table(result: dict) -> str:
    """The points, the floors, the fits and the targets as text."""
    fl = result["floor"]
    head = ("n", "L", "kind", "core", "backend", "mean µs", "p50 µs", "p99 µs", "CPU µs",
            "QP/solve", "backend",
            "reps", "max|Δx|", "LAPACK µs", "mj_step µs")
    lines = [" | ".join(head), "-" * 110]
    for p in result["scaling"]:
        lap = fl["lapack_s"].get(f"{p['n']}x{p['levels']}")
        lines.append(" | ".join([
            str(p["n"]), str(p["levels"]), p["kind"], p["core"], p["backend"],
            f"{p['tick_mean_s'] * 1e6:.1f}", f"{p['tick_p50_s'] * 1e6:.1f}",
            f"{p['tick_p99_s'] * 1e6:.1f}", f"{p['cpu_mean_s'] * 1e6:.1f}",
            f"{p['qp_per_solve']:.2f}", f"{p['backend_qp_per_solve']:.2f}", str(p["reps"]),
            f"{p['max_dx_vs_first']:.1e}" + ("" if p["ok"] else " FAILED"),
            f"{lap * 1e6:.1f}" if lap is not None else "",
            f"{fl['mujoco_step_s'][str(p['n'])] * 1e6:.1f}"]))
    lines.append("")
    lines.append("fitted exponents (log-log least squares; n from the points with n >= 14):")
    if not result["fit"]["series"]:
        ns = sorted({p["n"] for p in result["scaling"]})
        Ls = sorted({p["levels"] for p in result["scaling"]})
        lines.append(f"  none: a fit needs two sizes n >= 14 and two level counts (this run: n "
                     f"{', '.join(map(str, ns)) or '-'}; L {', '.join(map(str, Ls)) or '-'})")
    for s in result["fit"]["series"]:
        lines.append(f"  {s['core']:10s} {s['backend']:10s} {s['kind']:11s} "
                     f"time ~ n^{s['exponent_n']:.2f} (per L {s['exponent_n_range'][0]:.2f}.."
                     f"{s['exponent_n_range'][1]:.2f}) · L^{s['exponent_levels']:.2f} "
                     f"(per n {s['exponent_levels_range'][0]:.2f}.."
                     f"{s['exponent_levels_range'][1]:.2f})"
                     + (f"; medians: n^{s['exponent_n_p50']:.2f} · L^{s['exponent_levels_p50']:.2f}"
                        if "exponent_n_p50" in s else ""))
    api = result.get("public_api") or {}
    if api:
        lines.append("")
        lines.append(f"public API (n = {api['n']}, {api['levels']} levels, torque limits; median µs "
                     "per call): " + ", ".join(
                         f"{k[:-2]} {api[k] * 1e6:.1f}" for k in
                         ("solve_fresh_s", "solve_prebuilt_s", "prepared_s",
                          "prepared_views_s", "kernel_call_s", "kernel_bare_s"))
                     + f"; prepared / kernel call {api['prepared_vs_kernel']:.2f}x, prepared "
                     f"views / kernel call {api['views_vs_kernel']:.2f}x (/ bare call "
                     f"{api['views_vs_bare']:.2f}x)")
    lines.extend(daqp_lines(result.get("daqp")))
    lines.append("")
    lines.append("targets (this run):")
    met = targets(result)
    if not met:
        lines.append("  none measured: their points (the fits; n = 28 with 5 levels; n = 7 with 3 "
                     "and 12 levels) are not in this run")
    for t, m, v in met:
        lines.append(f"  {t}: {m} -> {v}")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, numpy "
                 f"{m['numpy']}, mujoco {m['mujoco']}; cores timed: {', '.join(result['cores'])}")
    return "\n".join(lines)


def daqp_lines(dq: dict | None) -> list[str]:
    """The DAQP comparison's lines of the table (:mod:`hqp_bench.runs.scaling_daqp`)."""
    if dq is None:
        return []
    if not dq.get("installed"):
        return ["", "DAQP: not installed (the optional extra: pip install 'hqp-bench[bench]'); "
                "its comparison is skipped"]
    first = dq["sets"][0]
    lines = ["", f"DAQP {dq['version']} hierarchical mode against HierarchicalQP.solve (n = "
                 f"{first['n']}, {first['levels']} levels, torque limits hard; median µs a solve; "
                 f"max|Δx| and torque-row violation against our answer over {first['variants']} "
                 "variants; daqp: its documented call, rows scaled to unit norm; daqp_weighted: "
                 "every row's soft weight rho_soft, the plain ||w||² per level):"]
    for r in dq["sets"]:
        parts = [f"ours {r['ours_s'] * 1e6:.1f}"]
        for way in ("daqp", "daqp_weighted"):
            lost = r[f"{way}_lost_level"]
            parts.append(f"{way} {r[f'{way}_s'] * 1e6:.1f} (max|Δx| {r[f'{way}_max_dx']:.1e}, "
                         f"violation {r[f'{way}_violation']:.1e}, "
                         + (f"loses {lost}'s optimum by {r[f'{way}_lost_by']:.3g}" if lost and
                            r[f"{way}_lost_by"] > 0 else
                            f"{lost} below ours by {-r[f'{way}_lost_by']:.3g}" if lost else
                            "every level's optimum kept")
                         + f", exit {','.join(map(str, r[f'{way}_exitflags']))})")
        lines.append(f"  {r['set']} ({r['bound_rows']} torque rows at a bound; ours' violation "
                     f"{r['ours_violation']:.1e}): " + "; ".join(parts))
    return lines


def plot(result: dict, path: str | Path) -> Path:
    """Log-log figure: time vs n per L and time vs L per n (headline core, first backend),
    with the O(L·n³) reference and the floors (MuJoCo step, LAPACK) of the same run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    head, be = result["fit"]["core"], result["fit"]["backend"]
    pts = [p for p in result["scaling"] if p["core"] == head and p["backend"] == be]
    eq = [p for p in pts if p["kind"] == "equality"]
    iq = [p for p in pts if p["kind"] == "inequality"]
    ns = sorted({p["n"] for p in eq})
    Ls = sorted({p["levels"] for p in eq})
    fl = result["floor"]
    # reference c·L·n³ through the geometric mean of the equality points with n >= 14
    big = [p for p in eq if p["n"] >= 14] or eq
    c = math.exp(np.mean([math.log(p["tick_mean_s"] / (p["levels"] * p["n"] ** 3)) for p in big]))
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    cmap = plt.get_cmap("viridis")
    for i, L in enumerate(Ls):
        col = cmap(i / max(1, len(Ls) - 1))
        sel = sorted((p for p in eq if p["levels"] == L), key=lambda p: p["n"])
        ax[0].plot([p["n"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "o-", color=col,
                   label=f"L={L}")
        sel = sorted((p for p in iq if p["levels"] == L), key=lambda p: p["n"])
        ax[0].plot([p["n"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "x--", color=col,
                   alpha=0.6)
        ax[0].plot(ns, [fl["lapack_s"][f"{n}x{L}"] * 1e3 for n in ns], ":", color=col, alpha=0.8)
    nn = np.array(ns, float)
    for L in (Ls[0], Ls[-1]):
        ax[0].plot(nn, c * L * nn ** 3 * 1e3, "-", color="0.6", lw=3, alpha=0.4)
    ax[0].plot(ns, [fl["mujoco_step_s"][str(n)] * 1e3 for n in ns], "k-.", label="mj_step")
    ax[0].plot([], [], ":", color="0.3", label="LAPACK floor")
    ax[0].plot([], [], "x--", color="0.3", label="+ inequality level")
    ax[0].plot([], [], "-", color="0.6", lw=3, alpha=0.4, label=f"c·L·n³ (L={Ls[0]}, {Ls[-1]})")
    ax[0].set(xscale="log", yscale="log", xlabel="n (variables)", ylabel="solve time (ms)",
              title=f"time vs n per L ({head} core, {be})")
    ax[0].set_xticks(ns, [str(n) for n in ns])
    ax[0].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[0].legend(fontsize=7, ncol=2)
    LL = np.array(Ls, float)
    for i, n in enumerate(ns):
        col = plt.get_cmap("plasma")(i / max(1, len(ns) - 1) * 0.85)
        sel = sorted((p for p in eq if p["n"] == n), key=lambda p: p["levels"])
        ax[1].plot([p["levels"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "o-",
                   color=col, label=f"n={n}")
        sel = sorted((p for p in iq if p["n"] == n), key=lambda p: p["levels"])
        ax[1].plot([p["levels"] for p in sel], [p["tick_mean_s"] * 1e3 for p in sel], "x--",
                   color=col, alpha=0.6)
        ax[1].plot(Ls, [fl["lapack_s"][f"{n}x{L}"] * 1e3 for L in Ls], ":", color=col, alpha=0.8)
        ax[1].plot(LL, c * LL * n ** 3 * 1e3, "-", color=col, lw=3, alpha=0.2)
        ax[1].axhline(fl["mujoco_step_s"][str(n)] * 1e3, color=col, ls="-.", lw=0.8)
    ax[1].plot([], [], "-", color="0.5", lw=3, alpha=0.3, label="c·L·n³")
    ax[1].plot([], [], ":", color="0.3", label="LAPACK floor")
    ax[1].plot([], [], "-.", color="0.3", lw=0.8, label="mj_step")
    ax[1].set(xscale="log", yscale="log", xlabel="L (task levels of 6 rows)",
              ylabel="solve time (ms)", title="time vs L per n")
    ax[1].set_xticks(Ls, [str(L) for L in Ls])
    ax[1].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

