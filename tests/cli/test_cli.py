"""The command line: run, validate, list, report, view; exit codes; the recording it writes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.cli.app import main
from hqp_bench.io.record import load
from hqp_bench.runs.sim import BATCH_TICKS

ROOT = Path(__file__).resolve().parents[2]


def _no_constant(name: str):
    raise ValueError(f"not JSON: {name}")


def strict_json(text: str):
    """Parse as strict JSON: NaN, Infinity and -Infinity are refused."""
    return json.loads(text, parse_constant=_no_constant)


def test_list_names_every_shipped_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("joint_limit", "singularity", "obstacle", "swap3"):
        assert name in out


def test_validate_ok_and_bad(tmp_path, capsys):
    assert main(["validate", "joint_limit", "swap3"]) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "scenarios" / "joint_limit.yaml").read_text().replace(
        "stack: [ee, posture]", "stack: [ee, ghost]"))
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "stack" in err and "ghost" in err


def test_validate_checks_a_sweep_file_variant_by_variant(tmp_path, capsys):
    """A sweep file is recognised and every variant validated, as ``sweep`` would."""
    sweep = ROOT / "scenarios" / "sweeps" / "transition_duration.yaml"
    assert main(["validate", str(sweep)]) == 0
    out = capsys.readouterr().out
    assert "ok (a sweep of swap3.yaml" in out and "variants" in out
    bad = tmp_path / "bad_sweep.yaml"
    bad.write_text(f"scenario: {ROOT / 'scenarios' / 'swap3.yaml'}\n"
                   "grid:\n  tasks.T2.kp: [100, -5]\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "variant" in err and "kp" in err and "-5" in err
    assert main(["validate", str(sweep), "--set", "duration=1"]) == 2
    assert "--set applies to scenario files" in capsys.readouterr().err


def test_run_writes_a_recording_and_report_reads_it(tmp_path, capsys):
    out = tmp_path / "runs"
    code = main(["run", "joint_limit", "--out", str(out), "--quiet", "--set", "duration=0.3"])
    assert code == 0
    path = out / "joint_limit.mcap"
    tr = load(path)
    assert tr.n_ticks == 600 and np.all(np.isfinite(tr.tau))
    assert "scenario" in tr.meta and "duration: 0.3" in tr.meta["scenario"]
    assert main(["run", "joint_limit", "--abrupt", "--out", str(out), "--quiet",
                 "--set", "duration=0.2"]) == 0
    assert (out / "joint_limit-abrupt.mcap").exists()
    capsys.readouterr()
    assert main(["report", str(path), "--json"]) == 0
    rep = strict_json(capsys.readouterr().out)  # RFC 8259: no NaN / Infinity
    assert rep["joint_limit"]["ticks"] == 600
    assert rep["joint_limit"]["min_obstacle_distance"] is None  # NaN (no obstacles) -> null
    assert main(["report", str(tmp_path / "missing.mcap")]) == 2


def test_out_of_range_singularity_keys_exit_2(tmp_path, capsys):
    for override, key in (("avoidance.singularity.filter_time=-0.05", "filter_time"),
                          ("avoidance.singularity.rate_limit=-1", "rate_limit"),
                          ("avoidance.singularity.w_high=0.01", "w_high")):
        assert main(["validate", "singularity", "--set", override]) == 2, override
        err = capsys.readouterr().err
        assert f"avoidance.singularity.{key}" in err and "\n" not in err.strip(), err


def test_run_rejects_bad_overrides_with_exit_2(tmp_path, capsys):
    assert main(["run", "joint_limit", "--out", str(tmp_path), "--quiet",
                 "--set", "tasks.ee.kp=abc"]) == 2
    assert "tasks.ee.kp=abc" in capsys.readouterr().err


def test_sigint_mid_run_leaves_a_readable_recording(tmp_path):
    """A real process, interrupted: exit code 130 and a file that decodes up to that point."""
    import signal
    import time

    out = tmp_path / "int.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "hqp_bench.cli", "run", "swap3", "--quiet",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until at least one batch is on disk (under the
        # recording's temporary name until it is finished)
        if any(p.stat().st_size > 50_000 for p in tmp_path.glob("int.mcap.partial-*")
               if p.exists()):
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    tr = load(out)
    assert BATCH_TICKS <= tr.n_ticks < 60000
    assert tr.interrupted
    assert any(e.kind == "transition_start" for e in tr.events)


def test_run_with_an_output_path_that_cannot_be_written_is_bad_input(tmp_path, capsys):
    """A recording path that is a directory, or below a file: one line, exit 2, no traceback."""
    (tmp_path / "dir.mcap").mkdir()
    (tmp_path / "file").write_text("")
    for out in (tmp_path / "dir.mcap", tmp_path / "file" / "x.mcap"):
        assert main(["run", "swap3", "--set", "duration=0.05", "--quiet", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("hqp-bench run: "), err
