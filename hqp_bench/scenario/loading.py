"""Loading a scenario: parse the YAML with its lines, apply the overrides, validate the schema,
place the first error, run the model-dependent checks; find and list the shipped scenarios.
"""

from __future__ import annotations

import copy
import typing
from pathlib import Path

import yaml
from pydantic import ValidationError

from hqp_bench.io.files import InputFileError, read_input_text
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario.checks import _Checker
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.overrides import _apply_override
from hqp_bench.scenario.placement import _Context, _get, _locate, _reason
from hqp_bench.scenario.schema import Scenario
from hqp_bench.spec_base import show as _show
from hqp_bench.scenario.yaml_lines import _Loader, _parse_yaml, _TooDeep

SCENARIOS_DIR = scenarios_dir()


def parse_scenario(text: str, source: str | Path = "<string>", overrides: typing.Iterable[str] = (),
                   base_dir: str | Path | None = None) -> Scenario:
    """Validate scenario YAML ``text`` (``source`` names it in errors; relative model paths are
    resolved against ``base_dir``, default the directory of ``source``)."""
    source = str(source)
    if base_dir is None:
        base_dir = Path(source).parent if source != "<string>" else Path.cwd()
    data, lines = _parse_yaml(text, source)
    if not isinstance(data, dict):
        raise ScenarioError(source, "", 1, "the scenario must be a YAML mapping of keys "
                            f"(name, duration, tasks, stack, ...), got {_show(data)}")
    overrides = [str(o) for o in overrides]
    applied: list[tuple[tuple, str]] = []
    if overrides:
        data = copy.deepcopy(data)
        for spec in overrides:
            try:
                applied.append((_apply_override(data, spec), spec))
            except ValueError as exc:
                key = spec.partition("=")[0].strip()
                raise ScenarioError(source, key, None, str(exc), override=spec) from None
    ctx = _Context(source, lines, applied)
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        errs = exc.errors()
        placed = []
        for k, e in enumerate(errs):
            place = _locate(tuple(e["loc"]))
            path = place.path
            if e["type"] == "union_tag_invalid" and isinstance(_get(data, path), dict):
                path = path + ("type",)
            placed.append((ctx.line(path) or 0, k, path, place, e))
        placed.sort(key=lambda x: (x[0], x[1]))  # the first problem in reading order
        _, _, path, place, e = placed[0]
        raise ctx.error(path, _reason(e, place)) from None
    sc._source = source
    sc._overrides = tuple(overrides)
    if overrides:
        header = f"# {source} with " + " ".join(f"--set {o}" for o in overrides) + "\n"
        sc._text = header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    else:
        sc._text = text
    _Checker(sc, data, ctx, Path(base_dir)).run()
    return sc


def load_scenario(path: str | Path, overrides: typing.Iterable[str] = ()) -> Scenario:
    """Load and validate a scenario file, after applying ``KEY.PATH=VALUE`` overrides."""
    p = Path(path)
    try:  # a regular file of at most 4 MiB: a FIFO, /dev/zero or a directory is refused
        text = read_input_text(p, "scenario file")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", None, "scenario file does not exist"
                            + _shipped_hint(p)) from None
    except InputFileError as exc:
        raise ScenarioError(str(path), "", None, str(exc).removeprefix(f"{p}: ")) from None
    return parse_scenario(text, str(path), overrides, base_dir=p.parent)


def _shipped_hint(path: Path) -> str:
    """For a missing file named like a shipped scenario (``swap3.yaml`` given from another
    folder): the name that runs it from anywhere, as the tail of the error."""
    try:
        # the top-level one first: swap3.yaml is `swap3`, not `iiwa14/swap3`
        found = sorted((f for f in Path(SCENARIOS_DIR).rglob("*.y*ml")  # the name is no pattern
                        if f.name == path.name and "sweeps" not in f.parent.parts),
                       key=lambda f: (len(f.relative_to(SCENARIOS_DIR).parts), f.as_posix()))
    except (OSError, ValueError):
        return ""
    if not found:
        return ""
    name = found[0].relative_to(SCENARIOS_DIR).with_suffix("").as_posix()
    return f" (the shipped scenario of that name is `{name}`: give that name, from any folder)"


def resolve_scenario(name_or_path: str | Path, directory: str | Path = SCENARIOS_DIR) -> Path:
    """A scenario file from a path, or from the name of a shipped scenario (``joint_limit``)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    cand = Path(directory) / f"{name_or_path}.yaml"
    return cand if cand.exists() else p


def list_scenarios(directory: str | Path = SCENARIOS_DIR) -> list[tuple[str, str]]:
    """``(name, description)`` of every ``*.yaml`` in ``directory`` (default: the shipped ones),
    sorted by file name. Reads only the two keys; use :func:`load_scenario` to validate."""
    out = []
    for f in sorted(Path(directory).glob("*.yaml")):
        try:
            data = yaml.load(read_input_text(f, "scenario file"), Loader=_Loader)
        except (yaml.YAMLError, OSError, ValueError, _TooDeep) as exc:
            out.append((f.stem, f"(unreadable: {type(exc).__name__})"))
            continue
        if not isinstance(data, dict):
            out.append((f.stem, "(not a scenario mapping)"))
            continue
        name = data.get("name", f.stem)
        desc = data.get("description", "")
        out.append((str(name), " ".join(str(desc).split())))
    return out


__all__ = ["parse_scenario", "load_scenario", "resolve_scenario", "list_scenarios", "SCENARIOS_DIR"]
