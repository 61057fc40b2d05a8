"""Scenario files: the YAML description of one experiment, validated before anything runs.

A scenario names the model, the initial configuration, the tasks, the initial stack, the timed
stack changes (events), the state-driven avoidance tasks and the obstacles. Loading it
(:func:`load_scenario`) parses the YAML with the line of every key, applies ``--set``
overrides, validates the structure with pydantic (``extra="forbid"`` everywhere, strict types,
finite numbers) and then the meaning against the model (names of tasks, joints, sites, geoms
and bodies, the stack through every event, joint limits, obstacles clear of the arm at the
start). Every problem is one :class:`ScenarioError` naming the file, the key path and the line::

    scenarios/x.yaml:12: tasks[1].kp: must be >= 0 (got -3)

One module per job:

* :mod:`.loading` -- ``parse_scenario``, ``load_scenario``, ``resolve_scenario``,
  ``list_scenarios`` (the order of the steps below);
* :mod:`.errors` -- ``ScenarioError`` and the key-path format;
* :mod:`.yaml_lines` -- the YAML dialect (YAML 1.2 numbers) and the line of every key;
* :mod:`.overrides` -- ``--set KEY.PATH=VALUE``;
* :mod:`.schema` -- the pydantic schema (``Scenario``, ``EventSpec``, ...);
* :mod:`.placement` -- where a pydantic error is (key path, line) and its one-line reason;
* :mod:`.mjcf` -- the scenario's MuJoCo model, compiled with its obstacles;
* :mod:`.checks` -- the model-dependent checks;
* :mod:`.build` -- turns a validated ``Scenario`` into a plant and a controller.

The public names (``from hqp_bench.scenario import load_scenario, ScenarioError, ...``) are
re-exported lazily, so importing a submodule loads nothing else. The schema's building blocks,
shared with the task types, avoidance kinds and trajectories, are below all of them in
:mod:`hqp_bench.spec_base`. Full reference: ``docs/scenarios.md``.
"""

from importlib import import_module

#: the public names and the module each lives in
_PUBLIC = {
    "Scenario": "schema", "ScenarioError": "errors", "format_key": "errors",
    "load_scenario": "loading", "parse_scenario": "loading", "list_scenarios": "loading",
    "resolve_scenario": "loading", "SCENARIOS_DIR": "loading",
}

__all__ = list(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_PUBLIC[name]}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
