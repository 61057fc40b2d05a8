"""A newcomer's first hour (issue 34): the viewer is found and says why it cannot open, progress
output stays readable off a terminal, messages point to what works, the recording keeps the
host's state and the summaries show it, the package metadata reads cleanly."""

from __future__ import annotations

import io
import os
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.cli.app import main
from hqp_bench.io import record
from hqp_bench.viz import viewer

ROOT = Path(__file__).resolve().parents[1]
VENV_RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture
def no_path(tmp_path, monkeypatch):
    """PATH without any `rerun` (the venv not activated)."""
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    return empty


@pytest.fixture
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "swap3.mcap"
    assert main(["run", "swap3", "--set", "duration=0.05", "--out", str(out), "--quiet"]) == 0
    return out


def _spawns(monkeypatch) -> list[dict]:
    """rerun.spawn replaced by a recorder of its keyword arguments (no viewer starts)."""
    import rerun

    calls: list[dict] = []
    monkeypatch.setattr(rerun, "spawn", lambda **kw: calls.append(kw))
    return calls


# ------------------------------------------------------------------ the viewer (items 1, 4)
def test_the_viewer_is_the_venvs_also_off_path(no_path, tmp_path):
    assert VENV_RERUN.is_file(), "the venv has rerun-sdk's `rerun`"
    assert viewer.viewer_executable() == str(VENV_RERUN)
    # no `rerun` beside that python: the one on PATH; neither: None
    other = tmp_path / "bin"
    other.mkdir()
    exe = other / "rerun"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    lonely = tmp_path / "py" / "python"
    assert viewer.viewer_executable(str(lonely), path=str(other)) == str(exe)
    assert viewer.viewer_executable(str(lonely), path=str(no_path)) is None


def test_a_display_is_needed_on_linux_only():
    assert "DISPLAY" in viewer.display_problem({}, "linux")
    assert viewer.display_problem({"DISPLAY": ":0"}, "linux") == ""
    assert viewer.display_problem({"WAYLAND_DISPLAY": "wayland-0"}, "linux") == ""
    assert viewer.display_problem({}, "darwin") == ""


def test_view_spawns_the_venvs_viewer_when_path_has_none(recording, no_path, monkeypatch, capsys):
    monkeypatch.setenv("DISPLAY", ":99")
    calls = _spawns(monkeypatch)
    assert main(["view", str(recording)]) == 0
    assert len(calls) == 1 and calls[0]["executable_path"] == str(VENV_RERUN)
    assert calls[0]["default_blueprint"] is not None
    assert capsys.readouterr().err == ""


def test_view_without_a_display_says_why_in_one_line(recording, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    calls = _spawns(monkeypatch)
    assert main(["view", str(recording)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no display" in err and "--save" in err, err
    assert calls == []


def test_view_save_names_a_command_that_works_without_the_venv_on_path(recording, no_path,
                                                                        tmp_path, capsys):
    out = tmp_path / "v.rrd"
    assert main(["view", str(recording), "--save", str(out)]) == 0
    said = capsys.readouterr().out
    assert f"open with: {VENV_RERUN} {out}" in said and "1 run)" in said


def test_run_view_without_a_display_runs_headless_with_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    calls = _spawns(monkeypatch)
    out = tmp_path / "r.mcap"
    assert main(["run", "swap3", "--set", "duration=0.05", "--view", "--out", str(out),
                 "--quiet"]) == 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--view" in err and "no display" in err, err
    assert calls == []
    assert record.load(out).n_ticks == 100


def test_run_rrd_prints_the_file_and_how_to_open_it(tmp_path, no_path, capsys):
    rrd = tmp_path / "live.rrd"
    assert main(["run", "swap3", "--set", "duration=0.05", "--rrd", str(rrd), "--out",
                 str(tmp_path / "r.mcap"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"live stream -> {rrd} (open with: {VENV_RERUN} {rrd})" in out


# ------------------------------------------------------------------ progress (item 3)
class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_off_a_terminal_progress_is_a_plain_line_every_few_seconds():
    from hqp_bench.runs.progress import Progress

    buf, clock = io.StringIO(), _Clock()
    p = Progress(8.0, "swap3", stream=buf, every=10.0, clock=clock,
                 text=lambda n, total, post: f"{n:.1f}/{total:.1f} s, {post}")
    for k in range(1, 81):  # 8 s of simulation over 40 s of wall clock
        clock.t = k * 0.5
        p.update(k * 0.1, f"RTF {k * 0.1 / clock.t:.2f}")
    p.close()
    p.close()
    lines = buf.getvalue().splitlines()
    assert "\r" not in buf.getvalue()
    assert len(lines) == 5, lines  # at 10, 20, 30, 40 s, and the end
    assert lines[-1] == "swap3: 8.0/8.0 s, RTF 0.20"


def test_a_short_run_off_a_terminal_prints_no_progress_at_all():
    from hqp_bench.runs.progress import Progress

    buf = io.StringIO()
    p = Progress(1.0, "short", stream=buf)
    p.update(1.0, "RTF 5")
    p.close()
    assert buf.getvalue() == ""


def test_on_a_terminal_each_update_draws_one_frame_with_its_postfix():
    from hqp_bench.runs.progress import Progress

    buf = io.StringIO()
    p = Progress(4.0, "swap3", stream=buf, tty=True, leave=True, mininterval=0,
                 bar_format="{desc}: {n:.1f}/{total:.1f} s{postfix}")
    for k in range(1, 5):
        p.update(float(k), f"RTF {k}")
    p.close()
    frames = [f.strip() for f in re.split(r"[\r\n]", buf.getvalue()) if f.strip()]
    assert frames[1:5] == [f"swap3: {k}.0/4.0 s, RTF {k}" for k in range(1, 5)], frames
    assert len(frames) <= 6  # the first (empty) frame, one per update, the final one


def test_a_run_off_a_terminal_writes_no_carriage_returns(tmp_path, capsys):
    assert main(["run", "swap3", "--set", "duration=0.05", "--out", str(tmp_path / "r.mcap")]) == 0
    captured = capsys.readouterr()
    assert "\r" not in captured.err + captured.out
    assert " , RTF" not in captured.err


# ------------------------------------------------------------------ messages (items 9, 10)
def test_a_shipped_scenario_given_as_a_file_elsewhere_names_the_shipped_name(tmp_path,
                                                                          monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "swap3.yaml", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "`swap3`" in err, err
    assert main(["validate", "chain7_reach.yaml"]) == 2
    assert "`scaling/chain7_reach`" in capsys.readouterr().err
    assert main(["validate", "no_such_thing.yaml"]) == 2
    assert "shipped" not in capsys.readouterr().err


def test_list_shows_the_scaling_scenarios_and_the_sweep_files(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for p in sorted((ROOT / "scenarios").glob("*/*.yaml")):
        assert f"  {p.parent.name}/{p.stem} " in out, p
    assert main(["validate", "sweeps/transition_duration"]) == 0  # the listed name works
    from hqp_bench.cli.app import build_parser
    from hqp_bench.runs.sweep.main import campaign_from_args

    camp = campaign_from_args(build_parser().parse_args(["sweep", "sweeps/transition_duration"]))
    assert Path(camp.source).name == "transition_duration.yaml" and camp.grid


def test_every_option_has_help_text():
    from hqp_bench.cli.app import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [f"{name} {'/'.join(a.option_strings) or a.dest}"
               for name, p in sub.choices.items() for a in p._actions
               if a.help is None and a.dest != "help"]
    assert not missing, missing


def test_golden_check_in_an_installed_copy_says_what_to_do(tmp_path, monkeypatch, capsys):
    from hqp_bench.runs import golden

    monkeypatch.setattr(golden, "checkout_root", lambda: None)
    monkeypatch.setattr(golden, "GOLDEN_DIR", tmp_path / "tests" / "golden")
    assert main(["golden", "--check", "swap3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "not in the installed package" in err and "--from" in err and "--out" in err
    assert "hqp-bench run swap3 --out swap3.mcap" in err


def test_summary_wording(tmp_path):
    from hqp_bench.runs.metrics import distance_cm
    from hqp_bench.runs.report import direction_reversals

    assert distance_cm(-0.0004) == "0.0 cm (contact)"
    assert distance_cm(-0.012) == "-1.2 cm (penetration)"
    assert distance_cm(0.18) == "18.0 cm"
    assert direction_reversals(np.array([0, 1, 0.0])) == 1


# ------------------------------------------------------------------ the host (item 12)
def test_the_recording_keeps_the_host_and_report_shows_it(recording, capsys):
    tr = record.load(recording)
    host = tr.meta["host"]
    assert 0 < host["probe_us"] < 1e5 and host["usable_cpus"] >= 1
    assert np.isfinite(host["loadavg_1min"])
    assert main(["report", str(recording)]) == 0
    table = capsys.readouterr().out
    assert "host probe (µs) / load" in table
    assert f"{host['probe_us']:.1f} / {host['loadavg_1min']:.1f}" in table
    assert main(["report", str(recording), "--json"]) == 0
    import json

    row = json.loads(capsys.readouterr().out)["swap3"]
    assert row["host_probe_us"] == pytest.approx(host["probe_us"])


def test_max_abs_q1_only_where_joint1_is_soft_limited(tmp_path, capsys):
    a, b = tmp_path / "joint_limit.mcap", tmp_path / "obstacle.mcap"
    for name, out in (("joint_limit", a), ("obstacle", b)):
        assert main(["run", name, "--set", "duration=0.02", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["report", str(a), str(b)]) == 0
    rows = {line.split("|")[1].strip(): line.split("|") for line in
            capsys.readouterr().out.splitlines()[2:]}
    col = 8  # max |q1| (°)
    assert rows["joint_limit"][col].strip() != "–"
    assert rows["obstacle"][col].strip() == "–"


# ------------------------------------------------------------------ packaging (item 11)
def test_pyproject_reads_without_deprecation_warnings():
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            apply_configuration(Distribution(), "pyproject.toml")
    finally:
        os.chdir(cwd)


def test_installed_versions_meet_every_declared_floor():
    import tomllib
    from importlib.metadata import version

    from packaging.requirements import Requirement

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    for dep in map(Requirement, deps):
        assert dep.specifier.contains(version(dep.name), prereleases=True), (dep, version(dep.name))


# ------------------------------------------------------------------ figures (item 6)
def test_transition_windows():
    from hqp_bench.signals.events import Event
    from hqp_bench.runs.report import transition_windows

    ev = [Event(0.0, "transition_start", "a"), Event(5.0, "transition_end", "a"),
          Event(6.0, "task_inserted", "x"), Event(6.0, "transition_start", "b")]
    assert transition_windows(ev, 9.0) == [(0.0, 5.0), (6.0, 9.0)]


def _figures_of(results, tmp_path, monkeypatch) -> dict:
    """The figures ``report._figures`` draws, by file name (kept open for the test)."""
    import matplotlib.pyplot as plt

    from hqp_bench.runs import report

    figs, close = {}, plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: figs.setdefault(len(figs), fig))
    paths = report._figures(results, tmp_path)
    out = {p.name: figs[k] for k, p in enumerate(paths)}
    monkeypatch.setattr(plt, "close", close)
    return out


def test_fig10b_shares_its_scale_marks_transitions_and_keeps_the_legend_off_the_data(
        tmp_path, monkeypatch):
    from hqp_bench.runs.runner import run_scenario

    results = {"swap3": run_scenario("swap3", duration=0.1, record=False),
               "swap3-abrupt": run_scenario("swap3", abrupt=True, duration=0.1, record=False)}
    fig = _figures_of(results, tmp_path, monkeypatch)["fig10b_swap3.png"]
    top, bottom = fig.axes[:2]
    assert top.get_ylim() == bottom.get_ylim()
    assert top.get_legend() is None and bottom.get_legend() is None and fig.legends
    assert top.patches, "the continuous run's transition window is shaded"
    assert any(len(set(line.get_xdata())) == 1 for line in bottom.get_lines()), \
        "the abrupt switch is a vertical line"
    assert (tmp_path / "fig10b_swap3.png").stat().st_size > 10_000


def test_fig9c_shows_the_activation_of_every_run_that_avoids(tmp_path, monkeypatch):
    from hqp_bench.runs.runner import run_scenario

    results = {"obstacle": run_scenario("obstacle", duration=0.05, record=False),
               "obstacle-abrupt": run_scenario("obstacle", abrupt=True, duration=0.05,
                                               record=False)}
    fig = _figures_of(results, tmp_path, monkeypatch)["fig9c_obstacle.png"]
    labels = [line.get_label() for line in fig.axes[1].get_lines()]
    assert [lb.split(":")[0] for lb in labels] == ["obstacle", "obstacle-abrupt"]


def test_heat_map_text_is_dark_on_light_cells():
    import matplotlib

    from hqp_bench.runs.sweep.summary import cell_text_color

    viridis = matplotlib.colormaps["viridis"]
    assert cell_text_color(viridis(1.0)) == "k"  # yellow
    assert cell_text_color(viridis(0.0)) == "w"  # dark purple


# ------------------------------------------------------------------ the view (item 5)
def _view_of(runs, tmp_path):
    from hqp_bench.viz import view

    out = tmp_path / "v.rrd"
    res = view.build_recording(runs, save=out)
    return res, out


def test_a_view_of_many_runs_keeps_one_scene_per_scenario_and_a_colour_key(tmp_path):
    import rerun.blueprint as rrb

    from hqp_bench.runs.runner import run_scenario
    from hqp_bench.viz import blueprint as layout

    a = run_scenario("swap3", duration=0.05, record=False).trace
    b = run_scenario("obstacle", duration=0.05, record=False).trace
    runs = [(f"s{k}", a) for k in range(4)] + [(f"o{k}", b) for k in range(3)]
    infos = [layout.run_info(lbl, k, tr) for k, (lbl, tr) in enumerate(runs)]
    assert len({i.rgb for i in infos}) == len(infos)  # no colour repeats
    res, out = _view_of(runs, tmp_path)
    infos = res["infos"]
    assert [i.is_ghost for i in infos] == [False, True, True, True, False, True, True]
    bp = layout.blueprint(infos)
    found: dict[str, list] = {}

    def walk(node):
        if isinstance(node, rrb.View):
            found.setdefault(type(node).__name__, []).append(node)
        for c in getattr(node, "contents", None) or []:
            if not isinstance(c, str):
                walk(c)

    walk(bp.root_container)
    spaces = [str(v.name) for v in found["Spatial3DView"]]
    assert len(spaces) == 2 and spaces[0].startswith("Arm — s0") and spaces[1].startswith("Arm — o0")
    assert len(found["TextLogView"]) == 1 and len(found["TextDocumentView"]) == 1
    titles = [str(v.name) for v in found["TimeSeriesView"]]
    assert all(len(t) < 160 for t in titles), max(titles, key=len)
    from rerun.chunk import RrdReader

    key = [ch for ch in RrdReader(out).stream() if ch.entity_path == f"/{layout.KEY_ENTITY}"]
    assert key, "the colour key is in the recording"


def test_joint_plots_span_the_motion_not_the_model_limits(reach_trace):
    from hqp_bench.viz import blueprint as layout

    info = layout.run_info("r", 0, reach_trace)
    lo, hi = info.q_range[0]
    (span,) = layout._q_axis([info], 0).range.as_arrow_array().to_pylist()
    assert span[0] < lo <= hi < span[1] and span[1] - span[0] < 2.0  # not ±2.9 rad


@pytest.fixture(scope="module")
def reach_trace():
    from hqp_bench.runs.demo import reach_demo

    return reach_demo(duration=0.3)


def test_event_rows_start_with_their_time_and_abrupt_ones_say_so():
    from hqp_bench.signals.events import Event
    from hqp_bench.viz.logger import event_text

    row = event_text(Event(6.0005, "transition_start", "T2 < T1 -> T1 < T2 [abrupt, 10 s]"),
                     "swap3-abrupt")
    assert row.startswith("   6.000 s  swap3-abrupt  transition_start") and "at once" in row
    assert "[abrupt, 10 s]" not in row


# ------------------------------------------------------------------ docs (item 8)
def test_the_golden_table_of_the_docs_is_golden_list():
    from hqp_bench.runs.golden import GOLDEN_CASES

    text = (ROOT / "docs" / "regression.md").read_text()
    block = text.split("| case | simulated |", 1)[1].split("\n\n", 1)[0]
    rows = [line.split(" | ") for line in block.splitlines() if line.startswith("| `")]
    table = [(name.strip("| `"), sim, what) for name, sim, what, _ in rows]
    assert table == [(c.name, f"{c.duration:g} s", c.covers) for c in GOLDEN_CASES]
