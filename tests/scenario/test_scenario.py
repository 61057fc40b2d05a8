"""Scenario files: schema, readable errors with key path and line, overrides, the builder.

The shipped scenarios and ``build(abrupt=True)`` are in ``test_scenario_build.py``.
"""

from __future__ import annotations

import copy
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hqp_bench.scenario.build import build
from hqp_bench.scenario.errors import ScenarioError, format_key
from hqp_bench.scenario.loading import SCENARIOS_DIR, load_scenario, parse_scenario
from hqp_bench.scenario.schema import Scenario
from hqp_bench.transition.strategies import STRATEGIES
from hqp_bench.transition.profiles import PROFILES

# A small valid scenario; the malformed cases below are edits of it (line numbers matter).
BASE = textwrap.dedent("""\
    name: t
    duration: 2.0
    tasks:
      - {name: ee, type: frame, kp: 400}
      - {name: posture, type: posture, kp: 100}
      - {name: fold, type: joints, joints: [joint1, joint4], kp: 100}
    stack: [ee, posture]
    """)
#   line:  1 name, 2 duration, 3 tasks, 4 ee, 5 posture, 6 fold, 7 stack, 8 (appended keys)


def sub(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def add(extra: str) -> str:
    return BASE + textwrap.dedent(extra)


def write(tmp_path: Path, text: str, name: str = "case.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_base_is_valid(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    assert isinstance(sc, Scenario)
    assert sc.stack == ["ee", "posture"] and sc.duration == 2.0
    assert sc.text == BASE and sc.source.endswith("case.yaml")
    assert np.allclose(sc.q0, [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])


POSITION_ONLY = textwrap.dedent("""\
    name: t
    duration: 2.0
    tasks:
      - {name: p, type: frame, position_only: true}
    stack: [p]
    avoidance: {singularity: {task: p}}
    """)

# ------------------------------------------------------------------ malformed: (id, yaml, key, line)
CASES = [
    # YAML itself
    ("yaml-syntax", "name: t\nduration: [1,\n", "", 3),
    ("yaml-duplicate-key", add("name: again\n"), "name", 8),
    ("not-a-mapping", "- name: t\n", "", 1),
    ("empty-file", "", "", 1),
    # unknown keys
    ("unknown-top-key", add("durration: 3\n"), "durration", 8),
    ("unknown-task-key", sub("kp: 400", "kpp: 400"), "tasks[0].kpp", 4),
    ("unknown-event-kind", add("events:\n  - {t: 0.5, duration: 1, remov: ee}\n"), "events[0].remov", 9),
    # wrong types
    ("duration-not-number", sub("duration: 2.0", "duration: abc"), "duration", 2),
    ("kp-not-number", sub("kp: 100}", "kp: abc}"), "tasks[1].kp", 5),
    ("bool-not-number", sub("duration: 2.0", "duration: true"), "duration", 2),
    ("tasks-not-list", "name: t\nduration: 1\ntasks: 3\nstack: [a]\n", "tasks", 3),
    ("position-only-not-bool", sub("kp: 400}", "kp: 400, position_only: maybe}"), "tasks[0].position_only", 4),
    ("unknown-task-type", sub("type: frame", "type: framee"), "tasks[0].type", 4),
    ("task-without-type", sub("type: frame, ", ""), "tasks[0]", 4),
    ("gain-wrong-length", sub("kp: 400", "kp: [1, 2, 3]"), "tasks[0].kp", 4),
    ("negative-gain", sub("kp: 100}", "kp: -3}"), "tasks[1].kp", 5),
    ("bad-scenario-name", sub("name: t", "name: Bad Name"), "name", 1),
    # missing required fields
    ("missing-duration", sub("duration: 2.0\n", ""), "duration", 1),
    ("missing-trajectory-duration",
     sub("kp: 400}", "kp: 400, trajectory: {type: quintic, offset: [0, 0, 0]}}"),
     "tasks[0].trajectory.duration", 4),
    ("missing-offset", sub("kp: 400}", "kp: 400, trajectory: {type: quintic, duration: 1}}"),
     "tasks[0].trajectory.offset", 4),
    ("replace-without-with", add("events:\n  - {t: 0.5, duration: 1, replace: ee}\n"), "events[0].with", 9),
    # unknown names
    ("unknown-stack-task", sub("stack: [ee, posture]", "stack: [ee, posturre]"), "stack[1]", 7),
    ("unknown-joint", sub("[joint1, joint4]", "[joint1, joint9]"), "tasks[2].joints[1]", 6),
    ("joint-name-not-string", sub("[joint1, joint4]", "[joint1, 4]"), "tasks[2].joints[1]", 6),
    ("joints-task-bad-trajectory-type", sub("kp: 100}\nstack", "kp: 100, trajectory: {type: spline}}\nstack"),
     "tasks[2].trajectory.type", 6),
    ("offset-wrong-length", sub("kp: 400}", "kp: 400, trajectory: {type: quintic, offset: [0, 0.1], duration: 1}}"),
     "tasks[0].trajectory.offset", 4),
    ("offset-deg-on-frame-task",
     sub("kp: 400}", "kp: 400, trajectory: {type: quintic, offset_deg: [0, 0, 1], duration: 1}}"),
     "tasks[0].trajectory.offset_deg", 4),
    ("ellipse-parallel-axes",
     sub("kp: 400}", "kp: 400, trajectory: {type: ellipse, a: 0.1, b: 0.1, u: [1, 0, 0], v: [2, 0, 0], period: 4}}"),
     "tasks[0].trajectory.v", 4),
    ("posture-target-outside-limits", sub("kp: 100}", "kp: 100, target_deg: [0, 0, 0, 0, 0, 90, 0]}"),
     "tasks[1].target_deg[3]", 5),
    ("unknown-site", sub("kp: 400}", "kp: 400, site: hand}"), "tasks[0].site", 4),
    ("unknown-link-geom", add("""\
        obstacles:
          - {name: ball, type: sphere, pos: [0.5, 0.5, 0.5], radius: 0.05}
        avoidance:
          obstacles: {links: [link3_c0, link9_c0]}
        """), "avoidance.obstacles.links[1]", 11),
    ("static-link-geom", add("""\
        obstacles:
          - {name: ball, type: sphere, pos: [0.5, 0.5, 0.5], radius: 0.05}
        avoidance:
          obstacles: {links: [link0_c0]}
        """), "avoidance.obstacles.links[0]", 11),
    ("unknown-soft-limit-joint", add("avoidance:\n  joint_limits:\n    soft_limits_deg: {joint8: [-10, 10]}\n"),
     "avoidance.joint_limits.soft_limits_deg.joint8", 10),
    ("unknown-push-body", add("plant:\n  pushes:\n    - {t: 1, duration: 0.1, body: link9, force: [0, 50, 0]}\n"),
     "plant.pushes[0].body", 10),
    ("unknown-keyframe", add("initial: {keyframe: home}\n"), "initial.keyframe", 8),
    ("duplicate-task-name", sub("name: fold", "name: ee"), "tasks[2].name", 6),
    ("reserved-task-name", sub("name: fold", "name: avoidance"), "tasks[2].name", 6),
    # stacks
    ("empty-stack", sub("stack: [ee, posture]", "stack: []"), "stack", 7),
    ("duplicate-stack", sub("stack: [ee, posture]", "stack: [ee, posture, ee]"), "stack[2]", 7),
    ("event-stack-unknown", add("events:\n  - {t: 0, duration: 1, stack: [posture, ee, nope]}\n"),
     "events[0].stack[2]", 9),
    ("event-stack-duplicate", add("events:\n  - {t: 0, duration: 1, stack: [posture, posture]}\n"),
     "events[0].stack[1]", 9),
    ("event-stack-unchanged", add("events:\n  - {t: 0, duration: 1, stack: [ee, posture]}\n"),
     "events[0].stack", 9),
    ("event-two-kinds", add("events:\n  - {t: 0, duration: 1, remove: ee, insert: fold}\n"),
     "events[0].remove", 9),
    ("event-no-kind", add("events:\n  - {t: 0, duration: 1}\n"), "events[0]", 9),
    # durations
    ("zero-duration", sub("duration: 2.0", "duration: 0"), "duration", 2),
    ("negative-duration", sub("duration: 2.0", "duration: -1"), "duration", 2),
    ("zero-trajectory-duration",
     sub("kp: 400}", "kp: 400, trajectory: {type: line, offset: [0, 0, 0.1], duration: 0}}"),
     "tasks[0].trajectory.duration", 4),
    ("zero-ellipse-period",
     sub("kp: 400}", "kp: 400, trajectory: {type: ellipse, a: 0.1, b: 0.1, period: 0}}"),
     "tasks[0].trajectory.period", 4),
    ("zero-event-duration", add("events:\n  - {t: 0.5, duration: 0, remove: ee}\n"), "events[0].duration", 9),
    ("negative-event-duration", add("events:\n  - {t: 0.5, duration: -1, remove: ee, strategy: abrupt}\n"),
     "events[0].duration", 9),
    ("negative-event-time", add("events:\n  - {t: -0.5, duration: 1, remove: ee}\n"), "events[0].t", 9),
    # overlaps and order
    ("overlapping-events", add("""\
        events:
          - {t: 0.5, duration: 1.0, insert: fold, level: 0}
          - {t: 1.0, duration: 0.5, remove: fold}
        """), "events[1].t", 10),
    ("events-out-of-order", add("""\
        events:
          - {t: 1.5, duration: 0.1, insert: fold}
          - {t: 1.0, duration: 0.1, remove: fold}
        """), "events[1].t", 10),
    # events against the stack at that time
    ("remove-not-in-stack", add("events:\n  - {t: 0.5, duration: 1, remove: fold}\n"), "events[0].remove", 9),
    ("insert-already-there", add("events:\n  - {t: 0.5, duration: 1, insert: ee}\n"), "events[0].insert", 9),
    ("remove-twice", add("""\
        events:
          - {t: 0.1, duration: 0.5, remove: ee}
          - {t: 1.0, duration: 0.5, remove: ee}
        """), "events[1].remove", 10),
    ("insert-level-out-of-range", add("events:\n  - {t: 0.5, duration: 1, insert: fold, level: 3}\n"),
     "events[0].level", 9),
    ("replace-with-present", add("events:\n  - {t: 0.5, duration: 1, replace: ee, with: posture}\n"),
     "events[0].with", 9),
    ("swap-not-in-stack", add("events:\n  - {t: 0.5, duration: 1, swap: [ee, fold]}\n"), "events[0].swap[1]", 9),
    ("remove-last-task", add("""\
        events:
          - {t: 0.1, duration: 0.5, remove: ee}
          - {t: 1.0, duration: 0.5, remove: posture}
        """), "events[1].remove", 10),
    # profile and strategy names
    ("unknown-profile", add("events:\n  - {t: 0.5, duration: 1, remove: ee, profile: cubic}\n"),
     "events[0].profile", 9),
    ("unknown-strategy", add("events:\n  - {t: 0.5, duration: 1, remove: ee, strategy: smooth}\n"),
     "events[0].strategy", 9),
    ("unknown-controller-strategy", add("controller: {strategy: blend}\n"), "controller.strategy", 8),
    ("unknown-backend", add("controller: {backend: osqp}\n"), "controller.backend", 8),
    ("unknown-core", add("controller: {core: fast}\n"), "controller.core", 8),
    # non-finite numbers
    ("nan-gain", sub("kp: 400", "kp: .nan"), "tasks[0].kp", 4),
    ("inf-duration", sub("duration: 2.0", "duration: .inf"), "duration", 2),
    ("nan-offset", sub("kp: 400}", "kp: 400, trajectory: {type: quintic, offset: [0, .nan, 0], duration: 1}}"),
     "tasks[0].trajectory.offset[1]", 4),
    ("nan-initial-q", add("initial: {q: [0, 0.3, 0, -1.2, 0, .nan, 0.785]}\n"), "initial.q[5]", 8),
    ("inf-obstacle-pos", add("obstacles:\n  - {name: b, type: sphere, pos: [.inf, 0, 0], radius: 0.1}\n"),
     "obstacles[0].pos[0]", 9),
    ("nan-event-time", add("events:\n  - {t: .nan, duration: 1, remove: ee}\n"), "events[0].t", 9),
    # initial configuration
    ("initial-outside-limits", add("initial: {q_deg: [0, 0, 0, 10, 0, 90, 45]}\n"), "initial.q_deg[3]", 8),
    ("initial-wrong-length", add("initial: {q: [0, 0, 0, -1, 0, 1]}\n"), "initial.q", 8),
    ("initial-two-ways", add("initial: {keyframe: ready, q: [0, 0, 0, -1, 0, 1, 0]}\n"), "initial.q", 8),
    ("initial-outside-soft-limits", add("""\
        initial: {q_deg: [15, -45, 0, -135, 0, 90, 45]}
        avoidance:
          joint_limits: {soft_limits_deg: {joint1: [-10, 10]}}
        """), "initial.q_deg[0]", 8),
    # joint-limit options
    ("soft-limit-reversed", add("avoidance:\n  joint_limits: {soft_limits_deg: {joint1: [10, -10]}}\n"),
     "avoidance.joint_limits.soft_limits_deg.joint1", 9),
    ("soft-limit-widens", add("avoidance:\n  joint_limits: {soft_limits_deg: {joint1: [-200, 10]}}\n"),
     "avoidance.joint_limits.soft_limits_deg.joint1", 9),
    ("buffer-too-wide", add("avoidance:\n  joint_limits: {buffer_deg: 12, soft_limits_deg: {joint1: [-10, 10]}}\n"),
     "avoidance.joint_limits.buffer_deg", 9),
    # obstacles
    ("obstacle-intersects-arm", add("obstacles:\n  - {name: b, type: sphere, pos: [0.3, 0, 0.59], radius: 0.05}\n"),
     "obstacles[0]", 9),
    ("obstacle-unknown-type", add("obstacles:\n  - {name: b, type: cone, pos: [1, 1, 1], radius: 0.05}\n"),
     "obstacles[0].type", 9),
    ("obstacle-zero-length-rod", add("obstacles:\n  - {name: r, type: capsule, from: [1, 1, 0], to: [1, 1, 0], radius: 0.02}\n"),
     "obstacles[0].to", 9),
    ("obstacle-name-clash", add("obstacles:\n  - {name: link3_c0, type: sphere, pos: [1, 1, 1], radius: 0.05}\n"),
     "obstacles[0].name", 9),
    ("obstacle-box-bad-size", add("obstacles:\n  - {name: b, type: box, pos: [1, 1, 1], size: [0.1, 0, 0.1]}\n"),
     "obstacles[0].size[1]", 9),
    ("obstacle-avoidance-without-obstacles", add("avoidance:\n  obstacles: {enabled: true}\n"),
     "avoidance.obstacles", 9),
    # singularity task
    ("singularity-unknown-task", add("avoidance:\n  singularity: {task: eee}\n"), "avoidance.singularity.task", 9),
    ("singularity-posture-task", add("avoidance:\n  singularity: {task: posture}\n"), "avoidance.singularity.task", 9),
    ("singularity-position-only", POSITION_ONLY, "avoidance.singularity.task", 6),
    ("singularity-missing-task", add("avoidance:\n  singularity: {enabled: true}\n"), "avoidance.singularity.task", 9),
    ("singularity-thresholds", add("avoidance:\n  singularity: {task: ee, w_low: 0.03, w_high: 0.02}\n"),
     "avoidance.singularity.w_high", 9),
    ("singularity-equal-thresholds", add("avoidance:\n  singularity: {task: ee, w_low: 0.02, w_high: 0.02}\n"),
     "avoidance.singularity.w_high", 9),
    ("singularity-negative-filter-time", add("avoidance:\n  singularity:\n    task: ee\n    filter_time: -0.1\n"),
     "avoidance.singularity.filter_time", 11),
    ("singularity-negative-rate-limit", add("avoidance:\n  singularity:\n    task: ee\n    rate_limit: -2\n"),
     "avoidance.singularity.rate_limit", 11),
    ("singularity-filter-time-not-a-number", add("avoidance:\n  singularity: {task: ee, filter_time: fast}\n"),
     "avoidance.singularity.filter_time", 9),
    # model
    ("model-missing", add("model: nowhere/robot.xml\n"), "model", 8),
]


@pytest.mark.parametrize("case_id, text, key, line", CASES, ids=[c[0] for c in CASES])
def test_malformed_scenario_gives_one_readable_error(tmp_path, case_id, text, key, line):
    path = write(tmp_path, text, f"{case_id}.yaml")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    err = exc.value
    assert err.key == key, str(err)
    assert err.line == line, str(err)
    msg = str(err)
    assert f"{case_id}.yaml" in msg and err.reason in msg
    assert "\n" not in msg  # one line
    prefix = f"{path}:{line}: " + (f"{key}: " if key else "")
    assert msg.startswith(prefix), msg


def test_error_format_matches_the_documented_example(tmp_path):
    path = write(tmp_path, sub("kp: 100}", "kp: -3}"), "x.yaml")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert str(exc.value) == f"{path}:5: tasks[1].kp: must be >= 0 (got -3)"
    assert (exc.value.path, exc.value.key, exc.value.line) == (str(path), "tasks[1].kp", 5)
    assert exc.value.reason == "must be >= 0 (got -3)"


def test_unknown_key_suggests_the_close_one(tmp_path):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(write(tmp_path, sub("kp: 400", "kpp: 400")))
    assert "did you mean 'kp'" in exc.value.reason


def test_model_that_does_not_load(tmp_path):
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body><joint/></worldbody></mujoco>")
    path = write(tmp_path, add("model: bad.xml\n"))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert (exc.value.key, exc.value.line) == ("model", 8)
    assert "does not load" in exc.value.reason


def test_model_path_is_relative_to_the_scenario_file(tmp_path):
    import shutil

    from hqp_bench.model.robot import DEFAULT_MODEL

    (tmp_path / "models").mkdir()
    shutil.copy(DEFAULT_MODEL, tmp_path / "models" / "arm.xml")
    sc = load_scenario(write(tmp_path, add("model: models/arm.xml\n")))
    assert sc.model_path == tmp_path / "models" / "arm.xml"
    assert build(sc).model.nq == 7


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "nope.yaml")
    assert "nope.yaml" in str(exc.value) and "does not exist" in str(exc.value)


def test_abrupt_event_may_have_zero_duration(tmp_path):
    sc = load_scenario(write(tmp_path, add("events:\n  - {t: 0.5, duration: 0, remove: ee, strategy: abrupt}\n")))
    assert sc.events[0].duration == 0.0


def test_touching_events_do_not_overlap(tmp_path):
    sc = load_scenario(write(tmp_path, add("""\
        events:
          - {t: 0.5, duration: 0.5, insert: fold, level: 0}
          - {t: 1.0, duration: 0.5, swap: [fold, ee]}
          - {t: 1.5, duration: 0.25, replace: fold, with: posture2}
        """).replace("  - {name: fold", "  - {name: posture2, type: posture}\n  - {name: fold")))
    assert [e.kind for e in sc.events] == ["insert", "swap", "replace"]


def test_literals_follow_the_runtime():
    from hqp_bench.scenario.schema import ControllerSpec, EventSpec
    import typing

    assert set(typing.get_args(EventSpec.model_fields["profile"].annotation)) == set(PROFILES)
    assert set(typing.get_args(ControllerSpec.model_fields["strategy"].annotation)) == set(STRATEGIES)


def test_format_key():
    assert format_key(("tasks", 1, "trajectory", "duration")) == "tasks[1].trajectory.duration"
    assert format_key(()) == ""


# ------------------------------------------------------------------ overrides
def test_overrides_change_values(tmp_path):
    path = write(tmp_path, add("avoidance:\n  joint_limits: {soft_limits_deg: {joint1: [-10, 10]}}\n"))
    sc = load_scenario(path, ["tasks.ee.kp=300", "tasks[1].kp=50", "duration=3",
                              "avoidance.joint_limits.enabled=false",
                              "avoidance.joint_limits.soft_limits_deg.joint1=[-20, 20]",
                              "stack=[posture, ee]", "controller.backend=quadprog",
                              "tasks.fold.joints[1]=joint2"])
    assert sc.task("ee").kp == 300.0 and sc.tasks[1].kp == 50.0
    assert sc.duration == 3.0 and sc.stack == ["posture", "ee"]
    assert sc.avoidance.joint_limits.enabled is False
    assert sc.avoidance.joint_limits.soft_limits_deg["joint1"] == [-20, 20]
    assert sc.controller.backend == "quadprog"
    assert sc.task("fold").joints == ["joint1", "joint2"]
    # the recorded text is the scenario after the overrides, and reloads to the same scenario
    assert "--set tasks.ee.kp=300" in sc.text
    again = parse_scenario(sc.text, "again.yaml")
    assert again.model_dump() == sc.model_dump()
    # the file itself is untouched by an override
    assert load_scenario(path).task("ee").kp == 400.0


def test_duration_override_may_cut_events_off():
    sc = load_scenario(SCENARIOS_DIR / "swap3.yaml", ["duration=2"])
    assert sc.duration == 2.0 and len(sc.events) == 3  # later events simply never start


def test_override_creates_missing_sections(tmp_path):
    sc = load_scenario(write(tmp_path, BASE), ["avoidance.joint_limits.buffer_deg=3"])
    assert sc.avoidance.joint_limits.buffer_deg == 3.0 and sc.avoidance.joint_limits.enabled


@pytest.mark.parametrize("text, value", [
    ("1e7", 1e7), ("1E-3", 1e-3), ("2.5e3", 2.5e3), ("-2.5e+3", -2.5e3), (".5e1", 5.0),
    ("2.e2", 200.0), ("1.0e+20", 1e20), ("400", 400), ("4.5", 4.5), ("1e", "1e"), ("e7", "e7"),
])
def test_yaml_1_2_exponent_numbers(text, value):
    """YAML 1.2 numbers (1e7 is a float; PyYAML's YAML 1.1 read it as a string); the rest as
    before, and PyYAML's own safe loader is left alone."""
    from hqp_bench.scenario.yaml_lines import load_yaml_value

    got = load_yaml_value(text)
    assert got == value and type(got) is type(value)
    assert yaml.safe_load("1e7") == "1e7"


def test_exponent_numbers_in_files_and_overrides(tmp_path):
    sc = load_scenario(write(tmp_path, sub("kp: 100}", "kp: 1e2}")), ["tasks.ee.kp=1e3",
                                                                     "tasks[2].kd=2.5E1"])
    assert sc.task("ee").kp == 1e3 and sc.task("posture").kp == 100.0
    assert sc.task("fold").kd == 25.0 and isinstance(sc.task("fold").kd, float)
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, BASE), ["tasks.ee.kp=-1e3"])
    assert str(e.value).endswith("tasks[0].kp: must be >= 0 (got -1000)")


BAD_OVERRIDES = [
    ("tasks.ee.kp=abc", "tasks[0].kp", "must be a number"),
    ("tasks.ee.kp=-1", "tasks[0].kp", "must be >= 0"),
    ("tasks.nope.kp=3", "tasks.nope.kp", "no item named 'nope'"),
    ("tasks[7].kp=3", "tasks[7].kp", "out of range"),
    ("duration=[1", "duration", "not valid YAML"),
    ("duration", "duration", "KEY.PATH=VALUE"),
    ("durashun=3", "durashun", "unknown key"),
    ("avoidance.foo.enabled=true", "avoidance.foo", "unknown key"),
    ("stack=[ee, nope]", "stack[1]", "unknown task 'nope'"),
    ("duration=.nan", "duration", "finite"),
    ("tasks..kp=3", "tasks..kp", "malformed key"),
    ("name.x=3", "name.x", "not a mapping or list"),
    ("stack.x=3", "stack.x", "no item named 'x'"),
]


@pytest.mark.parametrize("override, key, words", BAD_OVERRIDES, ids=[b[0] for b in BAD_OVERRIDES])
def test_bad_overrides_name_the_override(tmp_path, override, key, words):
    path = write(tmp_path, BASE, "base.yaml")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, [override])
    err = exc.value
    assert err.override == override and err.key == key, str(err)
    assert words in err.reason, str(err)
    assert str(err).startswith(f"{path}: --set {override}: ")


def test_file_error_is_not_blamed_on_an_unrelated_override(tmp_path):
    path = write(tmp_path, sub("kp: 100}", "kp: -3}"))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, ["duration=3"])
    assert exc.value.override is None and exc.value.line == 5


# ------------------------------------------------------------------ a full scenario
FULL = textwrap.dedent("""\
    name: full
    duration: 4.0
    initial: {q: [0, 0.3, 0, -1.2, 0, 1.5, 0.785]}
    tasks:
      - {name: ee, type: frame, kp: 400}
      - {name: posture, type: posture, kp: 100}
      - {name: fold, type: joints, joints: [joint1, joint4], kp: 100,
         trajectory: {type: quintic, offset_deg: [5, -5], start: 0, duration: 1}}
    stack: [ee, posture]
    events:
      - {t: 0.5, duration: 0.5, insert: fold, level: 1}
      - {t: 1.0, duration: 0.5, swap: [ee, fold], profile: tanh, strategy: interpolate}
      - {t: 2.0, duration: 0.5, remove: fold}
    avoidance:
      joint_limits: {soft_limits_deg: {joint1: [-10, 10]}}
      singularity: {task: ee}
      obstacles: {d_ref: 0.1}
    obstacles:
      - {name: ball, type: sphere, pos: [0.2, 0.45, 0.6], radius: 0.05}
    """)


# ------------------------------------------------------------------ property: never another exception
def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


SEED = yaml.safe_load(FULL)
SEED_PATHS = [p for p in _paths(SEED) if p]

values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["ee", "posture", "fold", "joint1", "link3_c0", "ready", "abrupt", "tanh"]),
    st.lists(st.floats(-3, 3), max_size=8), st.lists(st.text(max_size=5), max_size=4),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
)


@st.composite
def mutated(draw):
    data = copy.deepcopy(SEED)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(SEED_PATHS))
        parent = data
        try:
            for p in path[:-1]:
                parent = parent[p]
            last = path[-1]
            parent[last]
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, (dict, list)):  # an earlier mutation left a scalar here
            continue
        op = draw(st.sampled_from(["delete", "value", "nan", "dup", "rename"]))
        if op == "delete":
            del parent[last]
        elif op == "value":
            parent[last] = draw(values)
        elif op == "nan":
            parent[last] = float(draw(st.sampled_from(["nan", "inf", "-inf"])))
        elif op == "dup":
            if isinstance(parent[last], list) and parent[last]:
                parent[last].append(copy.deepcopy(parent[last][0]))
            elif isinstance(data.get("stack"), list):
                data["stack"].append(draw(st.sampled_from(data["stack"] or ["ee"])))
        elif op == "rename" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(last)
    return data


def _load_or_error(text: str):
    try:
        sc = parse_scenario(text, "mutant.yaml")
    except ScenarioError as err:
        assert str(err).startswith("mutant.yaml") and "\n" not in str(err)
        return None
    b = build(sc)  # a scenario that validates must also build
    s = b.plant.read()
    assert np.all(np.isfinite(b.controller.step(s.t, s.q, s.qd).tau))
    return sc


@settings(max_examples=100, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_scenario_loads_or_raises_scenario_error(data):
    _load_or_error(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.one_of(st.text(max_size=80),
                 st.lists(st.sampled_from(FULL.splitlines()), max_size=25).map("\n".join)))
def test_random_text_loads_or_raises_scenario_error(text):
    _load_or_error(text)


@pytest.mark.parametrize("extra, message", [
    ("avoidance: {joint_limits: {soft_limits_deg: {1: [-5, 5]}}}\n",
     "case.yaml:8: avoidance.joint_limits.soft_limits_deg[1]: must be a string (got 1)"),
    ("avoidance: {joint_limits: {soft_limits_deg: {joint1: [-5, x]}}}\n",
     "case.yaml:8: avoidance.joint_limits.soft_limits_deg.joint1[1]: must be a number (got 'x')"),
    ("avoidance: {joint_limits: {soft_limits_deg: {joint1: [-5]}}}\n",
     "case.yaml:8: avoidance.joint_limits.soft_limits_deg.joint1: must have exactly 2 values (got 1)"),
    ("tasks:\n  - {name: j, type: joints, joints: [joint1, 3]}\n",
     "case.yaml:5: tasks[0].joints[1]: must be a string (got 3)"),
    ("obstacles:\n  - {name: b, type: box, pos: [0, 0, 0], size: [1, 1, 1], colour: red}\n",
     "case.yaml:9: obstacles[0].colour: unknown key 'colour' (allowed: name, rgba, type, pos, size, "
     "euler_deg)"),
])
def test_errors_are_placed_from_pydantic_loc_and_schema(tmp_path, extra, message):
    """Dict keys (pydantic's '[key]'), a field named like its union tag (the joints field of a
    joints task), a union member's allowed keys: placed by walking loc with the schema."""
    text = add(extra) if not extra.startswith("tasks:") else sub(
        "tasks:\n  - {name: ee, type: frame, kp: 400}\n  - {name: posture, type: posture, kp: 100}\n"
        "  - {name: fold, type: joints, joints: [joint1, joint4], kp: 100}\nstack: [ee, posture]\n",
        "stack: [j]\n") + extra
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, text))
    assert str(e.value).endswith(message)
