"""`make run`'s summary and figures, on very short versions of the experiments."""

from pathlib import Path

from hqp_bench.runs.report import EXPERIMENTS, run_experiments


def test_experiments_write_summary_figures_and_recordings(tmp_path):
    short = [(label, scen, abrupt, overrides + ["duration=0.3"])
             for label, scen, abrupt, overrides in EXPERIMENTS]
    assert run_experiments(out=tmp_path, quiet=True, experiments=short,
                           strategy_scenarios=["swap3"], strategy_sets=["duration=0.3"],
                           band_sets=["duration=0.3"]) == 0
    text = (tmp_path / "summary.md").read_text()
    for label, *_ in EXPERIMENTS:
        assert f"| {label} |" in text  # one row per run, in both tables
        assert (tmp_path / f"{label}.mcap").exists()
    assert "9.1°" in text and "Per joint" in text
    assert "## Transition strategies side by side" in text and "| swap3 | jarquin | ok |" in text
    assert "EE completes" not in text and "only in the singular" not in text  # not the paper's
    assert "0.37 ± 0.13 ms" in text
    assert "## Singularity band (a campaign)" in text and "| 0.005-0.02 | ok |" in text
    assert "(singularity_band.png)" in text
    assert (tmp_path / "band" / "singularity-w0.01-0.05.mcap").exists()
    assert " ± " in text.split("| run |", 1)[1].split("\n")[2]  # the timings carry their std
    assert (tmp_path / "strategies" / "strategies.csv").exists()
    assert (tmp_path / "strategies" / "strategies_dtau.png").stat().st_size > 10_000
    for fig in ("fig7b_joint_limit", "fig8b_singularity", "fig9c_obstacle", "fig10b_swap3",
                "fig3_activation", "fig5_activation", "fig7c_joint_limit_ee"):
        p = Path(tmp_path / f"{fig}.png")
        assert p.exists() and p.stat().st_size > 10_000
        assert f"({fig}.png)" in text
