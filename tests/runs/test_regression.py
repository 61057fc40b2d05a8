"""Trace regression tests: every golden case against its golden, determinism, and that the
comparison does fail when it should (a 1 % gain change, a perturbed torque, bad files).

The goldens (tests/golden/*.npz) are made by ``make golden`` (``hqp-bench golden``), never
here. Tolerances and their justification: docs/regression.md.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import textwrap
import types
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.io.compare import (
    CHANNELS, DEFAULT_ATOL, Golden, add_compare_arguments, compare, compare_main,
    golden_from_trace, load_golden, save_golden,
)
from hqp_bench.runs.golden import (
    GOLDEN_CASES, GOLDEN_DIR, add_golden_arguments, case_by_name, check_case, golden_main,
    run_case,
)
from hqp_bench.io.record import write_mcap
from hqp_bench.runs.runner import run_scenario
from hqp_bench.scenario.loading import list_scenarios

ROOT = Path(__file__).resolve().parents[2]


def _no_constant(name: str):
    raise ValueError(f"not JSON: {name}")
pytestmark = pytest.mark.slow


@lru_cache(maxsize=None)
def _trace(name: str):
    """One run per golden case per session (the later tests reuse the golden tests' runs)."""
    return run_case(case_by_name(name))


def _golden(name: str) -> Golden:
    return load_golden(case_by_name(name).path())


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


# --------------------------------------------------------------------------- the golden set


def test_cases_cover_every_shipped_scenario_and_goldens_are_compact():
    shipped = {name for name, _ in list_scenarios()}
    have = {(c.scenario, c.abrupt) for c in GOLDEN_CASES}
    missing = sorted(f"{n}{' --abrupt' if ab else ''}" for n in shipped for ab in (False, True)
                     if (n, ab) not in have)
    assert not missing, f"shipped scenarios without a golden case: {missing}"
    total = 0
    for c in GOLDEN_CASES:
        p = c.path()
        assert p.is_file(), f"{p} missing: run `make golden`"
        g = load_golden(p)
        m = g.meta
        assert (m["scenario"], m["abrupt"], m["duration"], m["overrides"], m["decimation"]) == \
            (c.scenario, c.abrupt, c.duration, list(c.overrides), c.decimation), \
            f"{p} was made for another case definition: run `make golden`"
        assert g.header["error"] == ""
        assert g.duration == pytest.approx(c.duration)
        assert set(g.channels) == {"q", "tau", "beta", "task_error"}
        total += p.stat().st_size
    assert total < 5 * 2**20, f"goldens take {total / 2**20:.1f} MiB"


@pytest.mark.parametrize("case", GOLDEN_CASES, ids=lambda c: c.name)
def test_golden_case(case):
    rep = check_case(case, trace=_trace(case.name))
    if not rep.ok:
        print(rep.format())
    assert rep.ok, "\n" + rep.format()
    assert rep.n_compared == len(_golden(case.name).tick)
    assert rep.channel("qd").skipped == "not in the golden"


def test_golden_runs_trip_no_reflex():
    """The continuous cases run with the Panda's reflexes on and trip none (their goldens
    are unchanged by the drives); the abrupt ones would (a torque step of several Nm in a
    tick), so they run without reflexes (GoldenCase.reflexes)."""
    for case in GOLDEN_CASES:
        kinds = [e.kind for e in _trace(case.name).events]
        assert "reflex" not in kinds and "powered_off" not in kinds, case.name
        assert case.reflexes == (not case.abrupt), case.name


# --------------------------------------------------------------------------- determinism


def test_deterministic_in_one_process():
    """The same scenario twice in one process: q and tau bit for bit (joint_limit: the limit
    row is inserted at 1.806 s inside the window)."""
    first = _trace("joint_limit")
    second = run_case(case_by_name("joint_limit"))
    assert second.n_ticks == first.n_ticks
    assert _bits(second.q) == _bits(first.q)
    assert _bits(second.tau) == _bits(first.tau)


_CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    from hqp_bench.runs.runner import run_scenario
    tr = run_scenario("obstacle", record=False, duration=1.4).trace
    np.save(sys.argv[1], np.stack([tr.q, tr.tau]))
""")


def test_deterministic_across_processes(tmp_path):
    """obstacle (an avoidance row inserted at 1.251 s, kept in dicts) in two fresh processes
    with different hash seeds, and this process: q and tau bit for bit."""
    procs = []
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed,
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        out = tmp_path / f"run{seed}.npy"
        procs.append((out, subprocess.Popen([sys.executable, "-c", _CHILD, str(out)], env=env,
                                            cwd=tmp_path, stdout=subprocess.PIPE,
                                            stderr=subprocess.PIPE, text=True)))
    arrays = []
    for out, p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        arrays.append(np.load(out))
    assert arrays[0].shape == (2, 2800, 7)
    assert _bits(arrays[0]) == _bits(arrays[1])
    here = _trace("obstacle")  # 2 s run: its first 1.4 s are the same ticks
    assert _bits(arrays[0][0]) == _bits(here.q[:2800])
    assert _bits(arrays[0][1]) == _bits(here.tau[:2800])


# --------------------------------------------------------------------------- it can fail


def test_one_percent_gain_change_is_a_regression():
    """joint_limit with the posture gain 100 -> 101: q and tau are named. (A 1 % change of
    the EE gain, tasks.ee.kp=404, moves this trace by only 2e-8 rad / 1e-6 N m, inside the
    tolerance: the EE error it multiplies stays ~1e-8; see docs/regression.md.)"""
    case = case_by_name("joint_limit")
    tr = run_scenario(case.scenario, overrides=["tasks.posture.kp=101"], record=False,
                      duration=case.duration).trace
    rep = compare(tr, _golden("joint_limit"))
    text = rep.format()
    assert not rep.ok
    assert {"q", "tau"} <= set(rep.failed_channels), text
    assert rep.coverage_ok
    assert "REGRESSION" in text and "FAIL" in text
    for ch in ("q", "tau"):
        c = rep.channel(ch)
        assert c.worst.max_diff > 10 * c.atol, text
    # the posture gain acts once the EE move (from 0.5 s) pulls the arm off its posture
    assert 0.5 < rep.channel("q").first_exceedance.first_exceed_t < 2.5
    json.dumps(rep.as_dict())


def test_perturbed_torque_is_caught_at_the_right_joint_and_time():
    tr = copy.copy(_trace("joint_limit"))
    tr.tau = tr.tau.copy()
    tr.tau[tr.t >= 1.0 - 1e-9, 3] += 1e-3  # joint4, from t = 1 s on
    rep = compare(tr, _golden("joint_limit"))
    assert not rep.ok
    assert rep.failed_channels == ["tau"], rep.format()
    bad = rep.channel("tau").failed_columns
    assert [c.column for c in bad] == ["joint4"]
    assert bad[0].first_exceed_t == pytest.approx(1.0, abs=1e-9)
    assert bad[0].max_diff == pytest.approx(1e-3, rel=1e-6)
    assert bad[0].n_exceed == int(np.count_nonzero(_golden("joint_limit").t >= 1.0 - 1e-9))
    assert "joint4" in rep.format() and "1.0000 s" in rep.format()


def test_nan_pattern_differences_and_spans():
    g = _golden("joint_limit")
    full = _trace("joint_limit")
    # a task in use in the golden but not in the run from 2 s on
    tr = copy.copy(full)
    tr.beta = tr.beta.copy()
    j = tr.task_names.index("joint_limits")
    tr.beta[tr.t >= 2.0 - 1e-9, j] = np.nan
    rep = compare(tr, g, channels="beta")
    c = {x.column: x for x in rep.channel("beta").columns}["joint_limits"]
    assert not rep.ok and c.nan_mismatch > 0
    assert c.first_exceed_t == pytest.approx(2.0) and c.first_nan_mismatch_t == pytest.approx(2.0)
    assert "NaN" in rep.format()
    # a run shorter than the golden: the overlap is compared, and it is a failure
    short = copy.copy(full)
    short.n_ticks = 3000
    short = short.truncated()
    rep = compare(short, g)
    assert not rep.ok and not rep.coverage_ok and not rep.failed_channels
    assert any("before the golden" in n for n in rep.notes)
    # a golden shorter than the run (e.g. a full-length run against a CI golden): fine, noted
    cut = copy.copy(g)
    keep = g.t < 1.5
    cut.tick, cut.t = g.tick[keep], g.t[keep]
    cut.arrays = {k: v[keep] for k, v in g.arrays.items()}
    rep = compare(full, cut)
    assert rep.ok and any("compared the overlap" in n for n in rep.notes)
    # golden against golden, and a golden with qd against a run
    assert compare(g, g).ok
    with_qd = golden_from_trace(full, {"case": "x"}, channels=CHANNELS)
    rep = compare(full, with_qd)
    assert rep.ok and not rep.channel("qd").skipped


def test_unknown_channel_and_bad_tolerance_raise():
    g = _golden("joint_limit")
    with pytest.raises(ValueError, match="unknown channel"):
        compare(g, g, channels="q,torque")
    with pytest.raises(ValueError, match="unknown channel"):
        compare(g, g, atol="speed=1")
    assert compare(g, g, atol="tau=1e-3", rtol=0).channel("tau").atol == 1e-3
    assert compare(g, g).channel("q").atol == DEFAULT_ATOL["q"]


# --------------------------------------------------------------------------- hqp-bench compare


def _args(run, golden, **kw):
    return types.SimpleNamespace(run=str(run), golden=str(golden), atol=kw.get("atol"),
                                 rtol=kw.get("rtol"), channels=kw.get("channels"),
                                 json=kw.get("json", False))


def test_compare_main_exit_codes(tmp_path, capsys):
    case = case_by_name("joint_limit")
    golden = case.path()
    tr = _trace("joint_limit")
    good = write_mcap(tr, tmp_path / "good.mcap")
    bad_tr = copy.copy(tr)
    bad_tr.tau = tr.tau.copy()
    bad_tr.tau[tr.t >= 1.0 - 1e-9, 3] += 1e-3
    bad = write_mcap(bad_tr, tmp_path / "bad.mcap")

    assert compare_main(_args(good, golden)) == 0  # an MCAP run vs its golden
    out = capsys.readouterr().out
    assert ": OK" in out and "skipped" in out
    assert compare_main(_args(golden, golden)) == 0  # golden on both sides
    capsys.readouterr()
    assert compare_main(_args(good, golden, channels="q,tau", json=True)) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=_no_constant)  # strict JSON
    assert out["ok"] is True

    assert compare_main(_args(bad, golden)) == 1
    out = capsys.readouterr().out
    assert "REGRESSION" in out and "joint4" in out
    assert compare_main(_args(bad, golden, atol="tau=2e-3")) == 0  # looser tau: passes

    (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04 not really a zip")
    (tmp_path / "corrupt.mcap").write_bytes(b"\x00" * 64)
    save_golden(tr, tmp_path / "other_dt.npz", {"case": "x"})
    g2 = load_golden(tmp_path / "other_dt.npz")
    g2.dt = 0.001
    g2.header["dt"] = 0.001
    save_golden(g2, tmp_path / "other_dt.npz")
    capsys.readouterr()
    for args in (_args(tmp_path / "missing.mcap", golden),
                 _args(good, tmp_path / "missing.npz"),
                 _args(tmp_path / "corrupt.npz", golden),
                 _args(good, tmp_path / "corrupt.npz"),
                 _args(tmp_path / "corrupt.mcap", golden),
                 _args(good, golden, channels="q,torque"),
                 _args(good, golden, atol="-1"),
                 _args(good, golden, channels="qd"),  # nothing of it in the golden
                 _args(good, tmp_path / "other_dt.npz")):
        assert compare_main(args) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("hqp-bench compare: ") and err.count("\n") == 1, err


def test_own_golden_from_a_recording_via_the_cli_parsers(tmp_path, capsys):
    """What a user's CI does: record a run, make its golden once (golden --from), compare
    later runs with it; through the argparse options the CLI wires."""
    import argparse

    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command", required=True)
    add_compare_arguments(sub.add_parser("compare")).set_defaults(func=compare_main)
    add_golden_arguments(sub.add_parser("golden")).set_defaults(func=golden_main)
    run = write_mcap(_trace("joint_limit"), tmp_path / "mine.mcap")
    args = p.parse_args(["golden", "--from", str(run), "--out", str(tmp_path / "golden")])
    assert args.func(args) == 0
    made = tmp_path / "golden" / "mine.npz"
    assert made.is_file() and load_golden(made).meta["scenario"] == "joint_limit"
    args = p.parse_args(["compare", str(run), str(made), "--channels", "q,tau,beta"])
    assert args.func(args) == 0
    args = p.parse_args(["compare", str(run), str(case_by_name("joint_limit-abrupt").path())])
    assert args.func(args) == 1  # with vs without transitions: a different trace
    args = p.parse_args(["golden", "--from", str(tmp_path / "nope.mcap")])
    assert args.func(args) == 2
    args = p.parse_args(["golden", "no_such_case", "--check"])
    assert args.func(args) == 2
    args = p.parse_args(["golden", "--list"])
    capsys.readouterr()
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert all(c.name in out for c in GOLDEN_CASES)
    assert GOLDEN_DIR == ROOT / "tests" / "golden"
