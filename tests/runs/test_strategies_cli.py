"""The strategies side by side: the priority violation in closed loop, and
``hqp-bench strategies`` (its table, its not-applicable cells, its bad input)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.cli.app import main
from hqp_bench.runs.runner import run_scenario
from hqp_bench.runs.strategies import COLUMNS

# swap_deep's swap, short: the swap at 0.3-0.8 s of a 1 s run
SHORT = ["duration=1.0", "events[0].t=0.3", "events[0].duration=0.5"]


def _run(strategy: str):
    return run_scenario("swap_deep", overrides=SHORT + [f"controller.strategy={strategy}"],
                        record=False, measure_priority=True)


@pytest.fixture(scope="module")
def deep_runs():
    return {name: _run(name) for name in ("continuous", "weighted", "jarquin", "abrupt")}


def test_the_paper_keeps_the_kept_tasks_strict_and_weighted_does_not(deep_runs):
    """ee (above the swap) and posture (below) are kept: the paper's method leaves them what
    the strict hierarchy gives them (to rounding), the weighted level takes from ee."""
    cont, weighted = deep_runs["continuous"], deep_runs["weighted"]
    assert cont.priority.ticks > 900  # every transition tick measured
    assert cont.metrics.priority_violation < 1e-9
    assert set(cont.priority.per_task) == {"ee", "posture"}
    assert weighted.metrics.priority_violation > 1e-5
    assert weighted.priority.per_task["ee"] > 1e-5
    # jarquin merges only the swapped pair: ee above it stays strict
    assert deep_runs["jarquin"].metrics.priority_violation < 1e-9


def test_abrupt_jumps_where_continuous_does_not(deep_runs):
    assert deep_runs["abrupt"].metrics.max_dtau > 10 * deep_runs["continuous"].metrics.max_dtau
    # abrupt has no transition tick: nothing to measure
    assert np.isnan(deep_runs["abrupt"].metrics.priority_violation)


def test_the_timings_have_a_spread(deep_runs):
    m = deep_runs["continuous"].metrics
    assert m.tick_std_s >= 0 and m.tick_p99_s >= m.tick_p50_s


SWAP_UNDER_LIMITS = """\
name: jl_swap
model: panda
duration: 0.4
initial: {q: [0.0, 0.3, 0.0, -1.2, 0.0, 1.5, 0.785]}
tasks:
  - {name: ee, type: frame, site: ee, kp: 400}
  - {name: posture, type: posture, kp: 100}
stack: [ee, posture]
avoidance:
  joint_limits: {enabled: true}
events:
  - {t: 0.1, duration: 0.2, swap: [ee, posture]}
"""


def test_strategies_command_writes_every_cell(tmp_path: Path):
    scen = tmp_path / "jl_swap.yaml"
    scen.write_text(SWAP_UNDER_LIMITS)
    out = tmp_path / "out"
    code = main(["strategies", str(scen), "joint_limit", "--set", "duration=0.4",
                 "--strategy", "continuous", "--strategy", "jarquin", "--strategy", "idv",
                 "--strategy", "abrupt",
                 "--workers", "2", "--out", str(out)])
    assert code == 0
    with open(out / "strategies.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == COLUMNS
        rows = {(r["scenario"], r["strategy"]): r for r in reader}
    assert rows[("jl_swap", "continuous")]["status"] == "ok"
    assert float(rows[("jl_swap", "continuous")]["qp_per_tick_mean"]) > 2  # the swap ran
    assert rows[("jl_swap", "jarquin")]["status"].startswith(
        "not applicable: [9] cannot handle inequality tasks")
    assert rows[("jl_swap", "idv")]["status"].startswith("not applicable: [8]")
    assert rows[("jl_swap", "jarquin")]["max_dtau"] == ""
    assert rows[("joint_limit", "continuous")]["status"] == "ok"
    assert rows[("joint_limit", "idv")]["status"].startswith(
        "not applicable: the scenario has no stack change")
    # abrupt runs everywhere, as `run --abrupt` (a scenario without a stack change too)
    assert rows[("joint_limit", "abrupt")]["status"] == "ok"
    assert rows[("jl_swap", "abrupt")]["status"] == "ok"
    table = (out / "strategies.md").read_text()
    assert table.count("\n") == 10 and "| jl_swap | jarquin | not applicable" in table
    assert (out / "strategies.png").stat().st_size > 1000


@pytest.mark.parametrize("argv,message", [
    (["nope"], "nope: scenario file does not exist"),
    (["swap3", "--strategy", "fast"], "--strategy fast: unknown strategy"),
    (["swap3", "--workers", "0"], "--workers: must be >= 1"),
    (["swap3", "--set", "duration=-1"], "duration"),
])
def test_strategies_bad_input_exits_2(argv, message, tmp_path: Path, capsys):
    assert main(["strategies", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hqp-bench strategies: ") and message in err
    assert not (tmp_path / "o" / "strategies.csv").exists()


def test_strategies_out_must_be_a_folder(tmp_path: Path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["strategies", "swap3", "--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err



INSERT_ABOVE = """\
name: insert_above
model: panda
duration: 0.6
initial: {keyframe: ready}
tasks:
  - {name: reach, type: position, site: ee, kp: 400,
     trajectory: {type: quintic, offset: [0.0, 0.05, 0.0], start: 0.0, duration: 0.6}}
  - {name: wrist, type: joints, joints: [joint7], kp: 25,
     trajectory: {type: quintic, offset_deg: [20], start: 0.0, duration: 0.6}}
  - {name: posture, type: posture, kp: 25}
stack: [reach, posture]
events:
  - {t: 0.1, duration: 0.4, insert: wrist, level: 0}
"""


def test_a_task_inserted_above_a_kept_one_is_in_its_reference(tmp_path: Path):
    """posture is kept while wrist is inserted above everything: the blended cascade holds
    wrist above posture, so the strict reference for posture must have it (H_k: above it in
    the old or the new stack). With the old stack's tasks only, posture's reference would get
    the freedom wrist takes, and the paper's method would seem to violate a priority."""
    path = tmp_path / "insert_above.yaml"
    path.write_text(INSERT_ABOVE)
    res = run_scenario(path, record=False, measure_priority=True)
    assert set(res.priority.per_task) == {"reach", "posture"}
    assert res.priority.ticks > 700
    assert res.metrics.priority_violation < 1e-9


def test_replacement_keeps_the_tasks_above_and_below_strict():
    """replace's ee -> reach (1-3 s, cut at 2 s): wrist above and posture below are kept; the
    paper's method leaves them strict, the weighted level takes from wrist."""
    runs = {name: run_scenario("replace", overrides=["duration=2.0",
                                                     f"controller.strategy={name}"],
                               record=False, measure_priority=True)
            for name in ("continuous", "weighted")}
    cont, weighted = runs["continuous"], runs["weighted"]
    assert set(cont.priority.per_task) == {"wrist", "posture"}
    assert cont.priority.ticks > 1900
    assert cont.metrics.priority_violation < 1e-9
    assert weighted.priority.per_task["wrist"] > 1e-5


def test_the_default_scenarios_are_every_shipped_one():
    """`hqp-bench strategies` without scenarios (and `make run`) covers every shipped scenario:
    the paper's experiments first, in make run's order, then the ones made to tell the
    strategies apart."""
    from hqp_bench.runs.strategies import default_scenarios
    from hqp_bench.scenario.loading import list_scenarios

    names = default_scenarios()
    assert names[:4] == ["joint_limit", "singularity", "obstacle", "swap3"]
    assert sorted(names) == sorted(name for name, _ in list_scenarios())


def test_a_strategy_that_cannot_carry_an_event_is_bad_input(tmp_path: Path, capsys):
    """`run` and `validate` reject it before the run, naming the file, the key and the reason
    (exit 2), as any other scenario error."""
    scen = tmp_path / "jl_swap.yaml"
    scen.write_text(SWAP_UNDER_LIMITS.replace("swap: [ee, posture]}",
                                              "swap: [ee, posture], strategy: jarquin}"))
    assert main(["validate", str(scen)]) == 2
    err = capsys.readouterr().err
    line = SWAP_UNDER_LIMITS.splitlines().index("  - {t: 0.1, duration: 0.2, swap: [ee, posture]}") + 1
    assert f"jl_swap.yaml:{line}: events[0].strategy: strategy 'jarquin' is not applicable" in err
    assert "[9] cannot handle inequality tasks" in err
    assert main(["run", "replace", "--set", "controller.strategy=jarquin",
                 "--out", str(tmp_path / "r.mcap")]) == 2
    err = capsys.readouterr().err
    assert "controller.strategy: strategy 'jarquin' is not applicable to events[0]: [9] swaps" in err
    assert not (tmp_path / "r.mcap").exists()
