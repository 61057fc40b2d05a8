"""Reading a recording imports only what it needs: no controller, QP, proxsuite, scipy or MuJoCo."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hqp_bench.cli.app import main

#: modules (and everything under them) that reading a recording must not import
HEAVY = ("hqp_bench.control.controller", "hqp_bench.control.stack_edits", "hqp_bench.qp",
         "hqp_bench.transition", "hqp_bench.model", "hqp_bench.tasks", "hqp_bench.limits",
         "hqp_bench.scenario", "hqp_bench.runs.sim")
HEAVY_LIBRARIES = ("proxsuite", "quadprog", "scipy", "mujoco")


def _modules_after(code: str) -> set[str]:
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return set(json.loads(res.stdout.splitlines()[-1]))


def test_loading_a_recording_pulls_in_no_controller_qp_or_simulator(tmp_path):
    path = tmp_path / "swap3.mcap"
    assert main(["run", "swap3", "--out", str(path), "--quiet", "--set", "duration=0.05"]) == 0
    mods = _modules_after(f"from hqp_bench.record import load\ntr = load({str(path)!r})\n"
                          "assert tr.n_ticks == 100 and tr.events is not None")
    assert {"hqp_bench.record", "hqp_bench.io.record", "hqp_bench.signals.events", "hqp_bench.signals.trace"} <= mods
    heavy = sorted(m for m in mods if m.split(".")[0] in HEAVY_LIBRARIES
                   or any(m == h or m.startswith(h + ".") for h in HEAVY))
    assert heavy == [], heavy


def test_the_probe_sees_heavy_imports():
    """The check above can fail: importing the controller shows up in the probe."""
    mods = _modules_after("import hqp_bench.control.controller")
    assert "hqp_bench.control.controller" in mods and "hqp_bench.qp.hqp" in mods


def _documented_imports() -> list[str]:
    """Every ``from hqp_bench... import ...`` line of README.md and docs/*.md."""
    root = Path(__file__).resolve().parents[1]
    lines = []
    for doc in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        for line in doc.read_text(encoding="utf-8").splitlines():
            m = re.match(r"^\s*(from hqp_bench[\w.]* import [\w, ]+)\s*(#.*)?$", line)
            if m:
                lines.append(m.group(1))
    return lines


def test_the_documented_import_lines_work():
    lines = _documented_imports()
    assert "from hqp_bench.scenario import load_scenario, list_scenarios, ScenarioError" in lines
    for line in lines:
        exec(line, {})  # noqa: S102 (the docs' own lines)


def test_the_kept_import_paths_are_the_objects_one_home():
    """The re-exports that keep documented paths give the very objects of the new homes."""
    from hqp_bench import build as old_build
    from hqp_bench import record as old_record
    from hqp_bench import scenario
    from hqp_bench import sim as old_sim
    from hqp_bench.io import record
    from hqp_bench.runs import sim
    from hqp_bench.scenario import build, errors, loading, schema

    assert old_record.load is record.load and old_record.write_mcap is record.write_mcap
    assert old_record.recording is record.recording and old_record.__all__ == record.__all__
    assert old_build.build is build.build and old_sim.run is sim.run
    assert scenario.load_scenario is loading.load_scenario
    assert scenario.ScenarioError is errors.ScenarioError and scenario.Scenario is schema.Scenario
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        scenario.nonexistent  # noqa: B018


def test_the_console_script_names_the_cli_entry():
    import tomllib
    from importlib import import_module

    root = Path(__file__).resolve().parents[1]
    script = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]["hqp-bench"]
    module, _, func = script.partition(":")
    assert getattr(import_module(module), func) is import_module("hqp_bench.cli.app").main
