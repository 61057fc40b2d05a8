"""Reading a recording imports only what it needs: no controller, QP, proxsuite, scipy or MuJoCo."""

import json
import subprocess
import sys

from hqp_bench.cli import main

HEAVY = ("hqp_bench.control.controller", "hqp_bench.qp.hqp", "hqp_bench.qp.backends", "hqp_bench.transition",
         "hqp_bench.model.robot", "hqp_bench.tasks", "proxsuite", "quadprog", "scipy", "mujoco")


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
    assert {"hqp_bench.record", "hqp_bench.io.record", "hqp_bench.control.events"} <= mods
    heavy = sorted(m for m in mods if m.split(".")[0] in {h.split(".")[0] for h in HEAVY[6:]}
                   or any(m == h or m.startswith(h + ".") for h in HEAVY[:6]))
    assert heavy == [], heavy


def test_the_probe_sees_heavy_imports():
    """The check above can fail: importing the controller shows up in the probe."""
    mods = _modules_after("import hqp_bench.control.controller")
    assert "hqp_bench.control.controller" in mods and "hqp_bench.qp.hqp" in mods
