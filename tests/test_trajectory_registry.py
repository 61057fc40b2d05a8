"""The trajectory-kind registry: the schema, validation, building and the docs read it, and a
new kind is one class plus its spec, registered in its own module with no edit elsewhere."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.scenario.errors import ScenarioError

from hqp_bench.scenario.loading import parse_scenario
from hqp_bench.trajectory import (TRAJECTORY_KINDS, Ellipse, Hold, HoldSpec, Quintic,
                                  TrajectorySpecBase, register_trajectory_kind)

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """
name: traj
duration: 0.05
tasks:
  - {name: ee, type: position, trajectory: TRAJ}
  - {name: posture, type: posture, kp: 100}
stack: [ee, posture]
"""


def test_the_docs_list_the_registered_kinds():
    """The trajectory table of docs/scenarios.md names every registered kind (and only those)."""
    text = (ROOT / "docs" / "scenarios.md").read_text()
    table = text[text.index("### `trajectory`"):text.index("### `stack`")]
    listed = set(re.findall(r"^\| `(\w+)`(?: \(alias `(\w+)`\))? \|", table, re.M))
    names = {n for pair in listed for n in pair if n} - {"type"}  # the header row
    assert names == set(TRAJECTORY_KINDS), names ^ set(TRAJECTORY_KINDS)
    assert {"hold", "quintic", "line", "ellipse"} <= set(TRAJECTORY_KINDS)


def test_an_unknown_kind_lists_the_registered_ones():
    with pytest.raises(ScenarioError) as e:
        parse_scenario(SCENARIO.replace("TRAJ", "{type: spiral}"), "x.yaml")
    msg = str(e.value)
    assert msg.startswith("x.yaml:5: tasks[0].trajectory.type: unknown type 'spiral'"), msg
    assert f"(choose one of {', '.join(TRAJECTORY_KINDS)})" in msg


def test_a_kind_registered_after_the_schema_was_assembled_is_refused():
    """Silently unusable kinds would be worse: the error says what to import first."""

    class Late(TrajectorySpecBase):
        type: str  # no literal: refused before the timing check

    with pytest.raises(TypeError):
        register_trajectory_kind(Late)
    with pytest.raises(RuntimeError, match="before hqp_bench.tasks"):
        register_trajectory_kind(type("HoldAgain", (HoldSpec,), {}))


PLUGIN = '''
"""A throwaway trajectory kind in its own module: a constant-velocity ramp."""
from typing import Literal
from dataclasses import dataclass
import numpy as np
from hqp_bench.spec_base import Positive, SpecProblem
from hqp_bench.trajectory import Trajectory, TrajectorySpecBase, register_trajectory_kind


@dataclass
class Ramp(Trajectory):
    velocity: np.ndarray

    def __post_init__(self):
        self.dim = self.velocity.size

    def sample(self, t):
        return self.velocity * t, self.velocity.copy(), np.zeros(self.dim)


@register_trajectory_kind
class RampSpec(TrajectorySpecBase):
    type: Literal["ramp"]
    velocity: list[float]
    limit: Positive = 1.0

    def check(self, dim, angular, task, task_type):
        if len(self.velocity) != dim:
            raise SpecProblem(("velocity",), f"needs {dim} value(s) (got {len(self.velocity)})")

    def make(self, dim):
        return Ramp(np.asarray(self.velocity, float))
'''

DRIVER = '''
import sys
sys.path.insert(0, sys.argv[1])
import ramp_kind  # registers "ramp" before the schema is assembled
import numpy as np
from hqp_bench.scenario.build import build
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import parse_scenario
from hqp_bench.runs.sim import run
text = sys.argv[2]
sc = parse_scenario(text.replace("TRAJ", "{type: ramp, velocity: [0, 0.05, 0]}"), "r.yaml")
b = build(sc)
task = b.controller.tasks["ee"]
assert type(task.trajectory).__name__ == "Ramp", task.trajectory
tr = run(b.plant, b.controller, b.duration, b.ee_task)
assert tr.n_ticks == 100
for bad, want in (("{type: ramp, velocity: [0, 1]}", "tasks[0].trajectory.velocity: needs 3 value(s)"),
                  ("{type: ramp, velocity: [0, 0, 1], limit: 0}", "tasks[0].trajectory.limit: must be > 0"),
                  ("{type: ramp, velocity: [0, 0, 1], lim: 1}", "unknown key 'lim'; did you mean 'limit'?")):
    try:
        parse_scenario(text.replace("TRAJ", bad), "r.yaml")
    except ScenarioError as e:
        assert want in str(e), (want, str(e))
    else:
        raise AssertionError(bad)
try:
    parse_scenario(text.replace("TRAJ", "{type: spiral}"), "r.yaml")
except ScenarioError as e:
    assert "choose one of hold, quintic, line, ellipse, ramp" in str(e), str(e)
print("ok")
'''


def test_a_new_kind_needs_one_module_and_no_edit_elsewhere(tmp_path):
    """A module outside the package registers a kind; a scenario using it validates (its own
    checks, the generic key/number messages, the registry's list) and builds and runs."""
    (tmp_path / "ramp_kind.py").write_text(textwrap.dedent(PLUGIN))
    res = subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path), SCENARIO],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip().splitlines()[-1] == "ok"


@pytest.mark.parametrize("make", [
    lambda: Hold(3),
    lambda: Quintic([0.1, -0.2, 0.05], 0.3, 1.2),
    lambda: Quintic([0.4], 0.0, 0.0),  # a step at t0
    lambda: Ellipse(0.05, 0.1, [1.0, 0.0, 0.0], [0.0, 0.6, 0.8], 2.0, 0.2, 0.5),
], ids=["hold", "quintic", "quintic-step", "ellipse"])
def test_sample_into_writes_what_sample_returns(make):
    """The tasks' per-tick ``sample_into`` against ``sample``, to the bit, over the whole
    profile (before, during, after), into a buffer that holds the last call's values."""
    traj = make()
    out = np.full((3, traj.dim), np.nan)
    for t in np.linspace(-0.5, 3.0, 71):
        traj.sample_into(float(t), out)
        np.testing.assert_array_equal(out, np.array(traj.sample(float(t))), err_msg=f"t={t}")
