"""Campaigns (hqp-bench sweep): expansion, validation before running, rows, resume, engines."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.cli.app import main
from hqp_bench.runs.runner import run_scenario
from hqp_bench.scenario.loading import load_scenario, resolve_scenario
from hqp_bench.runs.sweep import worker
from hqp_bench.runs.sweep.main import run_campaign
from hqp_bench.runs.sweep.results import is_timing, read_journal
from hqp_bench.runs.sweep.spec import (Campaign, CampaignError, draws, expand, grid_axis, load_sweep_file,
                                  parse_distribution, random_key, split_values, validate, yaml_text)
from hqp_bench.runs.sweep.summary import plot

SWEEPS = Path(__file__).resolve().parents[2] / "scenarios" / "sweeps"
SHORT = ["--set", "duration=0.2"]


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _strict_json(path: Path):
    def no_constant(name):
        raise AssertionError(f"non-strict JSON constant {name} in {path}")

    return json.loads(path.read_text(), parse_constant=no_constant)


# ============================================================================ pure parts


def test_split_values_keeps_brackets_and_quotes():
    assert split_values("0.5,1") == ["0.5", "1"]
    assert split_values("[1, 2],{a: 1, b: 2},'x,y'") == ["[1, 2]", "{a: 1, b: 2}", "'x,y'"]


def test_yaml_text_reads_back_as_the_same_value():
    import yaml

    for v in [1e-05, 0.1, 3, -2.5e12, "abc", [1e-7, 2], {"t": 1.0}, True, None]:
        assert yaml.safe_load(yaml_text(v)) == v


def test_distributions_parse_draw_and_reject():
    rng = np.random.default_rng(0)
    u = parse_distribution("uniform(-1, 2)", "x")
    assert all(-1 <= u.draw(rng) < 2 for _ in range(100))
    c = parse_distribution("choice(a, 2, 3.5)", "x")
    assert {c.draw(rng) for _ in range(200)} == {"a", 2, 3.5}
    n = parse_distribution("normal(1, 0)", "x")
    assert n.draw(rng) == 1.0
    for bad, why in [("uniform(2, 1)", "a < b"), ("normal(0, -1)", "sigma >= 0"),
                     ("uniform(1)", "takes 2"), ("gauss(0, 1)", "not a distribution"),
                     ("choice()", "at least one"), ("uniform(0, .inf)", "finite")]:
        with pytest.raises(CampaignError, match=why):
            parse_distribution(bad, "x")


def test_expansion_is_the_cartesian_product_then_seeds_with_reproducible_draws():
    camp = Campaign(scenario=resolve_scenario("swap3"), sets=["duration=0.1"],
                    grid=[grid_axis("tasks.T1.kp=100,200"), grid_axis("tasks.T2.kp=1,2,3")],
                    random=[random_key("plant.noise_std=uniform(0, 1e-4)")], seeds=2)
    vs = expand(camp)
    assert len(vs) == 2 * 3 * 2
    assert [v.values["tasks.T1.kp"] for v in vs[:6]] == [100] * 6
    assert [v.values["tasks.T2.kp"] for v in vs[:6]] == [1, 1, 2, 2, 3, 3]
    assert [v.seed for v in vs[:4]] == [0, 1, 0, 1]
    # one draw per seed, the same at every grid point, reproducible from (random_seed, seed)
    for v in vs:
        assert v.values["plant.noise_std"] == draws(camp, v.seed)["plant.noise_std"]
    assert vs[0].values["plant.noise_std"] != vs[1].values["plant.noise_std"]
    assert expand(camp)[5].values == vs[5].values
    camp.random_seed = 1
    assert expand(camp)[0].values["plant.noise_std"] != vs[0].values["plant.noise_std"]
    assert "plant.seed=1" in vs[1].overrides
    validate(camp, vs)
    assert vs[1].scenario.plant.seed == 1 and vs[1].scenario.tasks[0].kp == 100
    assert len({v.hash for v in vs}) == len(vs)


def test_conflicting_keys_are_bad_input():
    base = dict(scenario=resolve_scenario("swap3"))
    with pytest.raises(CampaignError, match="also given by --set"):
        Campaign(**base, sets=["tasks.T1.kp=1"], grid=[grid_axis("tasks.T1.kp=1,2")]).check()
    with pytest.raises(CampaignError, match="--seeds sets it"):
        Campaign(**base, grid=[grid_axis("plant.seed=1,2")], seeds=3).check()
    with pytest.raises(CampaignError, match="needs a comma-separated"):
        grid_axis("tasks.T1.kp=1,,2")


def test_plot_kinds_follow_the_grid(tmp_path):
    rows = [{"a": a, "b": b, "m": a * b + s, "seed": s} for a in (1, 2, 3) for b in (0.1, 0.2) for s in (0, 1)]
    assert plot(tmp_path / "l.png", rows, ["a"], ["m"], reference=2.0) == "line"
    assert plot(tmp_path / "h.png", rows, ["a", "b"], ["m"]) == "heatmap"
    assert plot(tmp_path / "x.png", rows, [], ["m", "seed"]) == "histogram"
    assert all((tmp_path / f).stat().st_size > 1000 for f in ("l.png", "h.png", "x.png"))


def test_plant_seed_changes_only_the_noise():
    def run(overrides):
        return run_scenario("joint_limit", ["duration=0.05", "plant.noise_std=0.001", *overrides],
                            record=False).trace

    a, b, c = run([]), run(["plant.seed=0"]), run(["plant.seed=7"])
    assert np.array_equal(a.tau, b.tau)
    assert not np.allclose(a.tau, c.tau)


# ============================================================================ the command


def test_issue_target_four_rows_with_the_swept_columns(tmp_path, capsys):
    out = tmp_path / "D"
    code = main(["sweep", "swap3", "--set", "duration=0.3", "--grid", "events[0].duration=0.5,1",
                 "--grid", "tasks.T1.kp=100,200", "--workers", "2", "--out", str(out), "--quiet"])
    assert code == 0
    rows = _csv(out / "results.csv")
    assert len(rows) == 4
    cols = list(rows[0])
    assert cols[:6] == ["variant", "events[0].duration", "tasks.T1.kp", "seed", "status", "error"]
    for c in ("max_dtau", "max_torque_rate", "tick_mean_s", "min_obstacle_distance", "max_ee_deviation",
              "solver_failures", "tracking_rms.T2", "hash"):
        assert c in cols
    assert [(r["events[0].duration"], r["tasks.T1.kp"]) for r in rows] == [
        ("0.5", "100"), ("0.5", "200"), ("1", "100"), ("1", "200")]
    assert {r["status"] for r in rows} == {"ok"}
    assert all(r["min_obstacle_distance"] == "" for r in rows)  # NaN: no obstacles -> empty cell
    # independent reference: the same variant run directly
    ref = run_scenario("swap3", ["duration=0.3", "events[0].duration=1", "tasks.T1.kp=200"], record=False)
    assert float(rows[3]["max_dtau"]) == ref.metrics.max_dtau
    doc = _strict_json(out / "results.json")
    assert doc["rows"][0]["min_obstacle_distance"] is None
    assert doc["rows"][2]["events[0].duration"] == 1
    summary = (out / "summary.md").read_text()
    assert "figure.png" in summary and "heatmap" in summary and (out / "figure.png").exists()


def test_an_invalid_grid_value_exits_2_before_running_anything(tmp_path, capsys):
    out = tmp_path / "D"
    code = main(["sweep", "swap3", *SHORT, "--grid", "tasks.T2.kp=100,-5", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "variant v001" in err and "tasks.T2.kp=-5" in err and "tasks[1].kp: must be >= 0" in err
    assert not out.exists()


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    for argv, what in [(["--plot", "max_dtua"], "did you mean 'max_dtau'"),
                       (["--random", "tasks.T1.kp=uniform(5, 1)"], "a < b"),
                       (["--set", "tasks.T9.kp=1"], "no item named 'T9'"),
                       (["--seeds", "0"], "must be >= 1"),
                       (["--ray-address", "x:1"], "goes with --engine ray")]:
        assert main(["sweep", "swap3", *SHORT, *argv, "--out", str(tmp_path / "D")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and what in err, err
    assert main(["sweep", "no_such_scenario", "--out", str(tmp_path / "D")]) == 2
    assert not (tmp_path / "D").exists()


def test_engine_ray_without_ray_says_so(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert main(["sweep", "swap3", *SHORT, "--engine", "ray", "--out", str(tmp_path / "D")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'hqp-bench[ray]'" in err


def test_resume_skips_complete_variants_and_failed_rows_run_again(tmp_path, capsys):
    out = tmp_path / "D"
    base = ["sweep", "joint_limit", *SHORT, "--workers", "2", "--out", str(out), "--quiet"]
    assert main([*base, "--grid", "tasks.ee.kp=100,200"]) == 0
    first = _csv(out / "results.csv")
    assert main([*base, "--grid", "tasks.ee.kp=100,200"]) == 0
    assert "(0 run, 2 already complete)" in capsys.readouterr().out
    assert _csv(out / "results.csv") == first  # the same rows, timings included: nothing reran
    assert main([*base, "--grid", "tasks.ee.kp=100,200,300"]) == 0  # an extended grid
    assert "(1 run, 2 already complete)" in capsys.readouterr().out
    rows = _csv(out / "results.csv")
    assert len(rows) == 3 and rows[:2] == first
    # another campaign into the same directory is refused: nothing recorded is lost
    assert main([*base, "--grid", "tasks.ee.kp=7"]) == 2
    assert "another campaign" in capsys.readouterr().err
    assert len(_csv(out / "results.csv")) == 3

    # a failing variant is a row with its error, not the end of the campaign; exit 1
    camp = Campaign(scenario=resolve_scenario("joint_limit"), sets=["duration=0.2"],
                    grid=[grid_axis("tasks.ee.kp=100,400")], workers=2, record="failed")
    vs = expand(camp)
    validate(camp, vs)
    vs[1].hash = "0" * 16  # the worker's re-validation does not match: the run fails
    out2 = tmp_path / "F"
    assert run_campaign(camp, vs, out2, quiet=True) == 1
    rows = _csv(out2 / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert "does not validate to the campaign's scenario" in rows[1]["error"]
    assert "Failed variants" in (out2 / "summary.md").read_text()
    assert run_campaign(camp, vs, out2, quiet=True) == 1
    assert "(1 run, 1 already complete)" in capsys.readouterr().out


def test_ctrl_c_keeps_finished_rows_and_exits_130(tmp_path):
    out = tmp_path / "D"
    cmd = [sys.executable, "-m", "hqp_bench.cli", "sweep", "joint_limit", "--set", "duration=0.5",
           "--grid", "tasks.ee.kp=100,150,200,250,300,350,400,450", "--workers", "1", "--record", "none",
           "--out", str(out), "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            if (out / "rows.jsonl").exists() and (out / "rows.jsonl").read_text().count("\n") >= 1:
                break
            time.sleep(0.1)
        assert p.poll() is None, p.communicate()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    assert "interrupted" in err and "rerun the same command to resume" in err
    rows = _csv(out / "results.csv")
    assert 1 <= len(rows) < 8 and {r["status"] for r in rows} == {"ok"}
    assert len(read_journal(out)) == len(rows)


def test_workers_use_one_blas_thread():
    with ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=worker.init_worker) as ex:
        threads = ex.submit(worker.blas_threads).result()
        env = ex.submit(os.getenv, "OPENBLAS_NUM_THREADS").result()
    assert threads and set(threads) == {1} and env == "1"


# ============================================================================ sweep files


def test_shipped_campaigns_validate():
    for name, n in [("transition_duration", 12), ("push_robustness", 50)]:
        camp = load_sweep_file(SWEEPS / f"{name}.yaml")
        vs = expand(camp)
        assert len(vs) == n
        validate(camp, vs)
    pushes = [v.scenario.plant.pushes[0] for v in vs]
    assert len({p.force[0] for p in pushes}) == 50 and all(1.0 <= p.t <= 3.0 for p in pushes)
    assert len({v.scenario.plant.seed for v in vs}) == 50


def test_sweep_file_errors_name_the_line(tmp_path):
    f = tmp_path / "s.yaml"
    cases = [
        ("scenario: swap3\ngrid:\n  tasks.T1.kp: [1, 2]\nseeds: 0\n", "s.yaml:4: seeds: must be >= 1"),
        ("scenario: swap3\ngrids: {}\n", "s.yaml:2: grids: unknown key 'grids'"),
        ("scenario: swap3\nrandom:\n  tasks.T1.kp: uniform(3, 1)\n", "s.yaml:3: random['tasks.T1.kp']: uniform(a,b) needs a < b"),
        ("scenario: nothing_here\n", "s.yaml:1: scenario: no scenario 'nothing_here'"),
        ("scenario: swap3\ngrid:\n  tasks.T1.kp: []\n", "s.yaml:3: grid['tasks.T1.kp']: must not be empty"),
    ]
    for text, msg in cases:
        f.write_text(text)
        with pytest.raises(CampaignError) as exc:
            load_sweep_file(f)
        assert msg in str(exc.value), str(exc.value)


def test_a_sweep_file_runs_like_the_command_line(tmp_path, monkeypatch):
    f = tmp_path / "s.yaml"
    f.write_text("scenario: joint_limit\nset: {duration: 0.1}\ngrid:\n  tasks.ee.kp: [100, 200]\n"
                 "plot: [max_dtau, max_ee_deviation]\nrecord: none\n")
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(f), "--quiet", "--workers", "2"]) == 0  # --out: logs/sweeps/s
    (tmp_path / "logs" / "sweeps" / "s").rename(tmp_path / "a")
    assert main(["sweep", "joint_limit", "--set", "duration=0.1", "--grid", "tasks.ee.kp=100,200",
                 "--record", "none", "--out", str(tmp_path / "b"), "--quiet"]) == 0
    a, b = _csv(tmp_path / "a" / "results.csv"), _csv(tmp_path / "b" / "results.csv")
    same = [c for c in a[0] if not is_timing(c)]
    assert [[r[c] for c in same] for r in a] == [[r[c] for c in same] for r in b]


# ============================================================================ Ray, for real


@pytest.fixture
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_engine_gives_the_rows_of_the_process_engine(tmp_path, local_ray):
    args = ["sweep", "joint_limit", "--set", "duration=0.2", "--grid", "tasks.ee.kp=100,400",
            "--grid", "tasks.posture.kp=50,100", "--record", "none", "--quiet"]
    assert main([*args, "--engine", "ray", "--out", str(tmp_path / "ray")]) == 0
    assert local_ray.is_initialized()  # a Ray already running is used and left running
    assert main([*args, "--workers", "2", "--out", str(tmp_path / "proc")]) == 0
    r, p = _csv(tmp_path / "ray" / "results.csv"), _csv(tmp_path / "proc" / "results.csv")
    assert len(r) == 4 and list(r[0]) == list(p[0])
    same = [c for c in r[0] if not is_timing(c)]
    assert [[x[c] for c in same] for x in r] == [[x[c] for c in same] for x in p]
    assert all(math.isfinite(float(x["max_dtau"])) for x in r)


def test_max_ee_deviation_grows_with_a_push():
    def dev(pushes):  # (the drives only saturate: this push trips the Panda's torque-rate
        # reflex, 1,564 Nm/s at its first tick, and the braked arm hardly deviates)
        return run_scenario("joint_limit", ["duration=0.4", f"plant.pushes={pushes}",
                                            "drives.reflexes=false"],
                            record=False).metrics.max_ee_deviation

    calm = dev("[]")
    pushed = dev("[{t: 0.1, duration: 0.1, body: link7, force: [0, 0, 60]}]")
    assert 0 <= calm < 1e-3 and pushed > 5 * max(calm, 1e-4)


def test_record_all_writes_one_readable_recording_per_variant(tmp_path):
    from hqp_bench.io.record import load

    out = tmp_path / "D"
    assert main(["sweep", "joint_limit", "--set", "duration=0.1", "--grid", "tasks.ee.kp=100,200",
                 "--record", "all", "--workers", "2", "--out", str(out), "--quiet"]) == 0
    rows = _csv(out / "results.csv")
    paths = [Path(r["recording"]) for r in rows]
    assert [p.name for p in paths] == [f"{r['hash']}.mcap" for r in rows]
    for r, p in zip(rows, paths):
        tr = load(p)
        assert tr.n_ticks == 200
        assert float(np.abs(np.diff(tr.tau, axis=0)).max()) == pytest.approx(float(r["max_dtau"]), rel=1e-6)


def test_a_bad_plot_value_in_a_sweep_file_names_the_key(tmp_path, capsys):
    """`plot:` is an untagged union (a metric, a list, or a mapping): its errors point at the
    member the value was meant for, in one line, exit 2."""
    for text, what in [("plot: {metric: max_dtau, log_x: maybe}\n",
                        ":3: plot.log_x: must be true or false (got 'maybe')"),
                       ("plot: 5\n", ":3: plot: must be a string (got 5)")]:
        f = tmp_path / "s.yaml"
        f.write_text("scenario: swap3\ngrid: {duration: [0.1]}\n" + text)
        assert main(["sweep", str(f), "--out", str(tmp_path / "D"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.endswith(what), err


def test_an_output_folder_that_cannot_be_written_is_bad_input(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["sweep", "swap3", *SHORT, "--grid", "tasks.T1.kp=100",
                 "--out", str(blocker / "D"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot be written" in err, err
