"""The avoidance-kind registry: the ``avoidance`` schema, its checks and the builder read it;
a new kind is one module (source + spec) and no edit elsewhere."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hqp_bench.scenario.errors import ScenarioError

from hqp_bench.scenario.loading import load_scenario

from hqp_bench.scenario.schema import AvoidanceSpec
from hqp_bench.limits.avoidance import AVOIDANCE_KINDS

ROOT = Path(__file__).resolve().parents[2]


def test_the_schema_and_the_docs_have_the_registered_kinds():
    assert list(AVOIDANCE_KINDS) == ["joint_limits", "singularity", "obstacles"]
    assert list(AvoidanceSpec.model_fields) == list(AVOIDANCE_KINDS)
    text = (ROOT / "docs" / "scenarios.md").read_text()
    block = text[text.index("### `avoidance`"):]
    block = block[:block.index("```", block.index("```") + 3)]
    assert set(re.findall(r"^  (\w+):", block, re.M)) == set(AVOIDANCE_KINDS)


def test_an_unknown_kind_lists_the_registered_ones():
    with pytest.raises(ScenarioError) as e:
        load_scenario(ROOT / "scenarios" / "swap3.yaml", ["avoidance.joint_limit.enabled=true"])
    assert ("avoidance.joint_limit: unknown key 'joint_limit'; did you mean 'joint_limits'? "
            "(allowed: joint_limits, singularity, obstacles)") in str(e.value)


def test_a_kind_registered_after_the_schema_was_assembled_is_refused():
    from typing import ClassVar

    from hqp_bench.limits.avoidance import AvoidanceKindSpec, register_avoidance_kind

    class Late(AvoidanceKindSpec):
        key: ClassVar[str] = "late"

    with pytest.raises(RuntimeError, match="before hqp_bench.scenario"):
        register_avoidance_kind(Late)
    assert "late" not in AVOIDANCE_KINDS


PLUGIN = '''
"""A throwaway avoidance kind in its own module: a source that measures a fixed distance."""
from typing import ClassVar
from hqp_bench.spec_base import Positive, SpecProblem
from hqp_bench.limits.avoidance import (AvoidanceKindSpec, AvoidanceSource,
                                       register_avoidance_kind)


class Fence(AvoidanceSource):
    name = "fence"

    def __init__(self, distance):
        self.min_distance = distance

    def rows(self, robot, t):
        return []


@register_avoidance_kind
class FenceSpec(AvoidanceKindSpec):
    key: ClassVar[str] = "fence"
    distance: Positive = 1.0

    def check(self, ctx):
        if self.distance > 5:
            raise SpecProblem(("distance",), "must be <= 5 m")

    def make(self, ctx):
        return [Fence(self.distance)] if self.enabled else []
'''

DRIVER = '''
import sys
sys.path.insert(0, sys.argv[1])
import fence_kind  # registers avoidance.fence before the schema is assembled
from hqp_bench.scenario.build import build
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import load_scenario
path = sys.argv[2]
b = build(load_scenario(path, ["avoidance.fence.distance=0.5", "duration=0.01"]))
fences = [s for s in b.controller.avoidance if s.name == "fence"]
assert len(fences) == 1 and fences[0].min_distance == 0.5, b.controller.avoidance
try:
    load_scenario(path, ["avoidance.fence.distance=7"])
except ScenarioError as e:
    assert "avoidance.fence.distance: must be <= 5 m" in str(e), str(e)
else:
    raise AssertionError("not checked")
print("ok")
'''


def test_a_new_kind_needs_one_module_and_no_edit_elsewhere(tmp_path):
    (tmp_path / "fence_kind.py").write_text(textwrap.dedent(PLUGIN))
    res = subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path),
                          str(ROOT / "scenarios" / "swap3.yaml")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip().splitlines()[-1] == "ok"
