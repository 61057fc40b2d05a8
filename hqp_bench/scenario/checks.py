"""Scenario files: the YAML description of one experiment, validated before anything runs.

A scenario names the model, the initial configuration, the tasks, the initial stack, the timed
stack changes (events), the state-driven avoidance tasks and the obstacles. Loading it
(:func:`load_scenario`) parses the YAML with the line of every key, applies ``--set``
overrides, validates the structure with pydantic (``extra="forbid"`` everywhere, strict types,
finite numbers) and then the meaning against the model (names of tasks, joints, sites, geoms
and bodies, the stack through every event, joint limits, obstacles clear of the arm at the
start). Every problem is one :class:`ScenarioError` naming the file, the key path and the line::

    scenarios/x.yaml:12: tasks[1].kp: must be >= 0 (got -3)

:mod:`hqp_bench.scenario.build` turns a validated :class:`Scenario` into a plant and a controller.
Full reference: ``docs/scenarios.md``.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import mujoco
import numpy as np
import yaml
from pydantic import BaseModel, Field, PrivateAttr, ValidationError

import hqp_bench.limits  # noqa: F401  (registers the built-in avoidance kinds)
import hqp_bench.tasks  # noqa: F401  (registers the built-in task types)
from hqp_bench.qp.core import CORES  # (imports no numba: the kernel loads on first use)
from hqp_bench.qp.backends import DEFAULT_BACKEND, backend_names
from hqp_bench.resources import scenarios_dir
from hqp_bench.model.robot import DEFAULT_MODEL
from hqp_bench.control import stack_edits
from hqp_bench.scenario.spec_base import Name, NonNeg, Positive, SpecProblem, Vec3, type_tags
from hqp_bench.scenario.spec_base import SpecModel as _Model
from hqp_bench.scenario.spec_base import show as _show
from hqp_bench.scenario.spec_base import unknown as _unknown
from hqp_bench.scenario.spec_base import vector as _vec
from hqp_bench.limits.avoidance import AVOIDANCE_KINDS, AvoidanceContext, avoidance_spec_model
from hqp_bench.tasks.registry import ModelFacts, task_spec_union
from hqp_bench.transition.plans import STRATEGIES
from hqp_bench.transition.profiles import PROFILES

SCENARIOS_DIR = scenarios_dir()
BUILTIN_MODELS = {"panda": DEFAULT_MODEL}
BACKENDS = backend_names()  # the registered QP backends (hqp_bench.qp.backends)
MAX_DURATION = 3600.0  # s; a trace preallocates every tick (7.2 M ticks at 2 kHz)
EVENT_KINDS = ("stack", "insert", "remove", "replace", "swap")
_EPS = 1e-9  # s, tolerance of the event overlap test


# ============================================================================ the error


class ScenarioError(Exception):
    """One readable problem of a scenario: ``file:line: [--set K=V: ]key: reason``.

    ``path`` is the scenario file, ``key`` the key path (``tasks[1].trajectory.duration``,
    ``""`` for the whole document), ``line`` the 1-based YAML line (``None`` when there is none,
    e.g. a value that came from an override), ``reason`` one line, ``override`` the ``--set``
    argument the problem comes from (or ``None``).
    """

    def __init__(self, path: str, key: str, line: int | None, reason: str,
                 override: str | None = None) -> None:
        self.path = str(path)
        self.key = _one_line(key)
        self.line = line
        self.reason = _one_line(reason)
        self.override = override
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [f"{self.path}:{self.line}" if self.line else self.path]
        if self.override is not None:
            parts.append(f"--set {self.override}")
        if self.key:
            parts.append(self.key)
        parts.append(self.reason)
        return ": ".join(parts)

    def __reduce__(self):
        return (type(self), (self.path, self.key, self.line, self.reason, self.override))


def _one_line(s: str) -> str:
    return str(s).replace("\r", "\\r").replace("\n", "\\n")


_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_-]*$")


def format_key(path: tuple) -> str:
    """``("tasks", 1, "kp")`` -> ``tasks[1].kp`` (odd keys quoted: ``plant['a b']``)."""
    out = ""
    for p in path:
        if isinstance(p, int) and not isinstance(p, bool):
            out += f"[{p}]"
        elif isinstance(p, str) and _PLAIN_KEY.match(p):
            out += ("." if out else "") + p
        else:
            out += f"[{_show(p, 30)}]"
    return out


# ============================================================================ YAML with lines

_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MAX_NODES = 200_000  # guards against alias bombs


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 numbers; :func:`_parse_yaml` builds the data itself
    to record lines.

    PyYAML follows YAML 1.1, where a float needs a dot and a signed exponent, so ``1e7`` and
    ``2.5e3`` were strings. The YAML 1.2 core schema's exponent forms (``1e7``, ``1E-3``,
    ``.5e3``, ``2.e+4``) resolve to floats here; everything else stays as PyYAML reads it
    (why not ruamel.yaml: docs/scenarios.md, "YAML dialect").
    """


_Loader.add_implicit_resolver(  # copies SafeLoader's table for _Loader first; SafeLoader unchanged
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))


def load_yaml_value(text: str) -> Any:
    """One YAML value (a ``--set`` value) read with the scenario files' dialect."""
    return yaml.load(text, Loader=_Loader)


def _parse_yaml(text: str, source: str) -> tuple[Any, dict[tuple, int]]:
    """Safe-load ``text``; also return the 1-based line of every mapping key / sequence item."""
    lines: dict[tuple, int] = {(): 1}
    try:
        loader = _Loader(text)
    except yaml.reader.ReaderError as exc:  # non-printable characters
        line = text[: max(exc.position, 0)].count("\n") + 1
        raise ScenarioError(source, "", line, f"YAML error: character #x{exc.character:04x} "
                            "is not allowed") from None
    count = [0]

    def fail(node: yaml.Node, reason: str) -> ScenarioError:
        return ScenarioError(source, "", node.start_mark.line + 1, reason)

    def build(node: yaml.Node, path: tuple, active: frozenset) -> Any:
        count[0] += 1
        if count[0] > _MAX_NODES:
            raise fail(node, f"document too large (more than {_MAX_NODES} nodes after aliases)")
        if id(node) in active:
            raise fail(node, "recursive YAML alias")
        if isinstance(node, yaml.ScalarNode):
            return loader.construct_object(node, deep=True)
        active = active | {id(node)}
        if isinstance(node, yaml.SequenceNode):
            if node.tag != _SEQ_TAG:
                raise fail(node, f"unsupported YAML tag {node.tag!r}")
            out = []
            for i, item in enumerate(node.value):
                lines[path + (i,)] = item.start_mark.line + 1
                out.append(build(item, path + (i,), active))
            return out
        if isinstance(node, yaml.MappingNode):
            if node.tag != _MAP_TAG:
                raise fail(node, f"unsupported YAML tag {node.tag!r}")
            loader.flatten_mapping(node)  # merge keys (<<: *anchor)
            out: dict = {}
            first: dict = {}
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode):
                    raise fail(knode, "mapping keys must be plain scalars")
                key = loader.construct_object(knode, deep=True)
                try:
                    hash(key)
                except TypeError:
                    raise fail(knode, "mapping keys must be plain scalars") from None
                line = knode.start_mark.line + 1
                if key in out:
                    raise ScenarioError(source, format_key(path + (key,)), line,
                                        f"duplicate key {_show(key)} (first on line {first[key]})")
                first[key] = line
                lines[path + (key,)] = line
                out[key] = build(vnode, path + (key,), active)
            return out
        raise fail(node, f"unsupported YAML node {type(node).__name__}")

    try:
        node = loader.get_single_node()
        if node is None:
            return None, lines
        return build(node, (), frozenset()), lines
    except ScenarioError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        reason = " ".join(str(p) for p in (exc.context, exc.problem) if p) or "invalid YAML"
        raise ScenarioError(source, "", mark.line + 1 if mark else None,
                            f"YAML syntax error: {reason}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "", None, "YAML error: " + " ".join(str(exc).split())) from None
    except (ValueError, OverflowError, RecursionError) as exc:  # e.g. bad timestamps, deep nesting
        raise ScenarioError(source, "", None, f"YAML error: {type(exc).__name__}: {exc}") from None
    finally:
        loader.dispose()


# ============================================================================ schema

#: one item of ``tasks``: the tagged union of every registered task type (hqp_bench.tasks.registry)
TaskSpec = task_spec_union()


# ---------------------------------------------------------------- events
class EventSpec(_Model):
    """One timed stack change: exactly one of stack / insert / remove / replace / swap."""

    t: NonNeg
    duration: NonNeg  # > 0 unless the strategy is abrupt (checked later)
    profile: Literal[tuple(sorted(PROFILES))] = "smoothstep"  # type: ignore[valid-type]
    strategy: Literal[STRATEGIES] | None = None  # type: ignore[valid-type]  # None: controller.strategy
    label: str = ""
    stack: Annotated[list[str], Field(min_length=1)] | None = None
    insert: str | None = None
    level: Annotated[int, Field(ge=0)] | None = None  # with insert; default 0 (the top)
    remove: str | None = None
    replace: str | None = None
    with_: str | None = Field(None, alias="with")
    swap: Annotated[list[str], _vec(2)] | None = None

    @property
    def kind(self) -> str:
        for k in EVENT_KINDS:
            if getattr(self, k) is not None:
                return k
        raise ValueError("event without a kind")  # excluded by validation

    @property
    def edit_args(self) -> tuple:
        """The arguments of the stack edit (:mod:`hqp_bench.control.stack_edits`) of an insert, remove,
        replace or swap event: ``stack_edits.apply(ev.kind, stack, ev.edit_args)``."""
        return {"insert": lambda: (self.insert, self.level or 0), "remove": lambda: (self.remove,),
                "replace": lambda: (self.replace, self.with_),
                "swap": lambda: tuple(self.swap)}[self.kind]()


# ---------------------------------------------------------------- avoidance
#: ``avoidance``: one optional key per registered avoidance kind (hqp_bench.limits.avoidance)
AvoidanceSpec = avoidance_spec_model(_Model)


# ---------------------------------------------------------------- obstacles
Rgba = Annotated[list[Annotated[float, Field(ge=0, le=1)]], _vec(4)]


class _ObstacleSpec(_Model):
    name: Name
    rgba: Rgba = [0.85, 0.3, 0.2, 0.6]


class SphereSpec(_ObstacleSpec):
    type: Literal["sphere"]
    pos: Vec3
    radius: Positive


class SegmentSpec(_ObstacleSpec):
    """Capsule or cylinder between two points (MuJoCo ``fromto``)."""

    type: Literal["capsule", "cylinder"]
    from_: Vec3 = Field(alias="from")
    to: Vec3
    radius: Positive


class BoxSpec(_ObstacleSpec):
    type: Literal["box"]
    pos: Vec3
    size: Annotated[list[Positive], _vec(3)]  # half-extents, m
    euler_deg: Vec3 = [0.0, 0.0, 0.0]  # intrinsic x-y-z (MuJoCo's default eulerseq)


ObstacleSpec = Annotated[Union[SphereSpec, SegmentSpec, BoxSpec], Field(discriminator="type")]


# ---------------------------------------------------------------- the rest
class InitialSpec(_Model):
    """Exactly one of ``keyframe``, ``q`` (rad), ``q_deg`` (degrees)."""

    keyframe: str | None = None
    q: list[float] | None = None
    q_deg: list[float] | None = None


class ControllerSpec(_Model):
    backend: Literal[BACKENDS] = DEFAULT_BACKEND  # type: ignore[valid-type]
    core: Literal[CORES] = "compiled"  # type: ignore[valid-type]  # the cascade's implementation
    torque_limits: bool = True
    strategy: Literal[STRATEGIES] = "continuous"  # type: ignore[valid-type]
    on_fault: Literal["continue", "stop"] = "continue"  # safe fallback, or end the run cleanly
    realtime: bool = False  # pace at wall-clock 2 kHz with deadlines (docs/plant.md)


class PushSpec(_Model):
    """An external force (N, world frame) at a body's centre of mass during [t, t + duration)."""

    t: NonNeg
    duration: Positive
    body: str
    force: Vec3


class PlantSpec(_Model):
    """Plant realism options (kept for the plant; see docs/scenarios.md)."""

    noise_std: NonNeg = 0.0  # rad, std of the joint-position measurement noise
    seed: Annotated[int, Field(ge=0)] = 0  # of the noise generator (sweeps: --seeds)
    delay_ticks: Annotated[int, Field(ge=0, le=1000)] = 0
    friction: bool = False  # the identified Gaz et al. joint friction
    pushes: list[PushSpec] = []


class Scenario(_Model):
    """A validated scenario. ``text``: its YAML after overrides; ``source``: the file."""

    name: Annotated[str, Field(pattern=r"^[a-z0-9_-]+$")]
    description: str = ""
    model: str = "panda"
    duration: Annotated[float, Field(gt=0, le=MAX_DURATION)]
    initial: InitialSpec = InitialSpec(keyframe="ready")
    controller: ControllerSpec = ControllerSpec()
    plant: PlantSpec = PlantSpec()
    tasks: Annotated[list[TaskSpec], Field(min_length=1)]
    stack: Annotated[list[str], Field(min_length=1)]
    events: list[EventSpec] = []
    avoidance: AvoidanceSpec = AvoidanceSpec()
    obstacles: list[ObstacleSpec] = []

    _source: str = PrivateAttr("<string>")
    _text: str = PrivateAttr("")
    _overrides: tuple[str, ...] = PrivateAttr(())
    _model_path: Path = PrivateAttr(DEFAULT_MODEL)
    _q0: np.ndarray = PrivateAttr(None)
    _joint_index: dict[str, int] = PrivateAttr(default_factory=dict)

    # ------------------------------------------------------------ derived facts
    @property
    def source(self) -> str:
        """The scenario file (``<string>`` when parsed from text)."""
        return self._source

    @property
    def text(self) -> str:
        """The scenario YAML after overrides (the file's own text when there were none)."""
        return self._text

    @property
    def overrides(self) -> tuple[str, ...]:
        return self._overrides

    @property
    def model_path(self) -> Path:
        """The resolved MJCF file."""
        return self._model_path

    @property
    def q0(self) -> np.ndarray:
        """The initial configuration (rad)."""
        return self._q0.copy()

    def joint_index(self, name: str) -> int:
        """0-based index (into q) of a joint named in the YAML (``joint1`` -> 0)."""
        return self._joint_index[name]

    def task(self, name: str):
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)

    @property
    def obstacle_names(self) -> list[str]:
        return [o.name for o in self.obstacles]

    def compile_model(self) -> mujoco.MjModel:
        """A fresh MjModel: the scenario's model with its obstacles added as world geoms."""
        return _compile(self._model_path, self.obstacles)


# ============================================================================ pydantic errors -> key paths


def _unwrap(ann: Any) -> Any:
    """Strip Annotated and Optional."""
    while True:
        origin = typing.get_origin(ann)
        if origin is Annotated:
            ann = typing.get_args(ann)[0]
        elif origin in (Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(args) == 1:
                ann = args[0]
            else:
                return ann
        else:
            return ann


def _union_members(ann: Any) -> list[type[BaseModel]]:
    ann = _unwrap(ann)
    if typing.get_origin(ann) in (Union, types.UnionType):
        return [a for a in typing.get_args(ann) if isinstance(a, type) and issubclass(a, BaseModel)]
    return []


def _field_by_key(model: type[BaseModel], key: Any):
    for name, f in model.model_fields.items():
        if (f.alias or name) == key:
            return f
    return None


def _keys(model: type[BaseModel]) -> list[str]:
    return [f.alias or name for name, f in model.model_fields.items()]


class _Place(typing.NamedTuple):
    """Where one pydantic error is, read off its ``loc`` with the schema."""

    path: tuple  # the key path into the raw data (union tags dropped)
    owner: type[BaseModel] | None  # the model whose key the last element is (extra keys)
    schema: Any  # the annotation of the value at ``path`` (a union: its tags)


def _locate(loc: tuple, root: type[BaseModel] | None = None) -> _Place:
    """Walk pydantic's ``loc`` tuple alongside the schema that produced it (``root``, by
    default :class:`Scenario`; a sweep file passes its own).

    Each element is, by the schema at that point: a discriminated union's tag (pydantic inserts
    the member's tag before the member's fields; dropped from the path), a model field's key, a
    list index, or a dict key (followed by pydantic's ``'[key]'`` element when the key itself is
    invalid; dropped). Nothing is guessed from the data, so a field named like its task type
    (the ``joints`` field of a ``joints`` task) is no special case.
    """
    ann: Any = Scenario if root is None else root
    owner: type[BaseModel] | None = None
    path: list = []
    i = 0
    while i < len(loc):
        p = loc[i]
        ann = _unwrap(ann)
        members = _union_members(ann)
        if members:
            # a tagged union names the member's tag; an untagged (smart) one its class name
            member = next((m for m in members if p in type_tags(m) or p == m.__name__), None)
            if member is None:
                if isinstance(p, str) and not any(type_tags(m) for m in members):
                    i += 1  # an untagged union's non-model member ('str', 'list[str]')
                break
            ann = member
            i += 1
            continue
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            f = _field_by_key(ann, p)
            owner, ann = ann, (f.annotation if f is not None else None)
        else:
            origin, args = typing.get_origin(ann), typing.get_args(ann)
            if origin is list and args:
                ann = args[0]
            elif origin is dict and len(args) == 2:
                ann = args[1]
                if i + 1 < len(loc) and loc[i + 1] == "[key]":
                    i += 1
            else:
                break
        path.append(p)
        i += 1
    return _Place(tuple(path + [p for p in loc[i:] if not isinstance(p, str) or p != "[key]"]),
                  owner, ann)


def _reason(err: dict, place: _Place) -> str:
    """The one-line reason of a pydantic error, from its type, ctx and input."""
    t = err["type"]
    ctx = err.get("ctx") or {}
    got = _show(err.get("input"))
    if t == "missing":
        return "required key is missing"
    if t == "extra_forbidden":
        key = place.path[-1] if place.path else "?"
        if place.owner is not None:
            allowed = _keys(place.owner)
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            return f"unknown key {_show(key)}{hint} (allowed: {', '.join(allowed)})"
        return f"unknown key {_show(key)}"
    if t in ("union_tag_invalid", "union_tag_not_found"):
        members = _union_members(place.schema)
        tags = [tag for m in members for tag in type_tags(m)]
        what = ", ".join(tags) if tags else str(ctx.get("expected_tags", ""))
        if t == "union_tag_not_found":
            return f"needs a 'type' key (one of {what})" if what else "needs a 'type' key"
        return f"unknown type {_show(ctx.get('tag'))} (choose one of {what})"
    if t == "greater_than":
        return f"must be > {ctx.get('gt')} (got {got})"
    if t == "greater_than_equal":
        return f"must be >= {ctx.get('ge')} (got {got})"
    if t == "less_than":
        return f"must be < {ctx.get('lt')} (got {got})"
    if t == "less_than_equal":
        return f"must be <= {ctx.get('le')} (got {got})"
    if t == "finite_number":
        return f"must be a finite number (got {got})"
    if t in ("float_type", "float_parsing"):
        return f"must be a number (got {got})"
    if t in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer (got {got})"
    if t in ("bool_type", "bool_parsing"):
        return f"must be true or false (got {got})"
    if t in ("string_type",):
        return f"must be a string (got {got})"
    if t in ("list_type", "tuple_type"):
        return f"must be a list (got {got})"
    if t in ("dict_type", "model_type", "model_attributes_type", "mapping_type"):
        return f"must be a mapping (got {got})"
    if t == "invalid_key":
        return f"keys must be strings (got {got})"
    if t == "too_short":
        n = ctx.get("min_length")
        return "must not be empty" if n == 1 else f"needs at least {n} items (got {ctx.get('actual_length')})"
    if t == "too_long":
        return f"needs at most {ctx.get('max_length')} items (got {ctx.get('actual_length')})"
    if t == "literal_error":
        return f"must be one of {ctx.get('expected')} (got {got})"
    if t == "string_pattern_mismatch":
        return f"must match {ctx.get('pattern')} (got {got})"
    if t == "value_error":
        return str(err["msg"]).removeprefix("Value error, ")
    if t in ("vector_length", "gain"):
        return str(err["msg"])
    return f"{err['msg']} (got {got})"


def _has(cur: Any, p: Any) -> bool:
    if isinstance(cur, dict):
        return p in cur
    if isinstance(cur, list):
        return isinstance(p, int) and not isinstance(p, bool) and 0 <= p < len(cur)
    return False


def _get(data: Any, path: tuple) -> Any:
    cur = data
    for p in path:
        if not _has(cur, p):
            return None
        cur = cur[p]
    return cur


# ============================================================================ overrides

_PART = re.compile(r"^([^\[\]=]+)?((?:\[-?\d+\])*)$")


def _parse_key(key: str) -> list:
    tokens: list = []
    if not key:
        raise ValueError("empty key")
    for part in key.split("."):
        m = _PART.match(part.strip())
        if not m or (m.group(1) is None and not m.group(2)):
            raise ValueError(f"malformed key path {key!r} (expected e.g. tasks[0].kp or tasks.ee.kp)")
        if m.group(1) is not None:
            tokens.append(m.group(1).strip())
        tokens.extend(int(i) for i in re.findall(r"\[(-?\d+)\]", m.group(2)))
    return tokens


def _apply_override(data: dict, spec: str) -> tuple:
    """Apply ``KEY.PATH=VALUE`` to ``data`` in place; returns the resolved data path."""
    if "=" not in spec:
        raise ValueError("expected KEY.PATH=VALUE")
    key, _, text = spec.partition("=")
    tokens = _parse_key(key.strip())
    try:
        value = load_yaml_value(text) if text.strip() else None
    except yaml.YAMLError as exc:
        raise ValueError(f"value is not valid YAML: {str(exc).splitlines()[0]}") from None
    except (ValueError, OverflowError, RecursionError) as exc:
        raise ValueError(f"value is not valid YAML: {exc}") from None
    cur: Any = data
    path: list = []
    for i, tok in enumerate(tokens):
        last = i == len(tokens) - 1
        where = format_key(tuple(path)) or "the scenario"
        if isinstance(cur, dict):
            if isinstance(tok, int):
                raise ValueError(f"{where} is a mapping, not a list: cannot index it with [{tok}]")
            if last:
                cur[tok] = value
            elif not isinstance(cur.get(tok), (dict, list)):
                if tok in cur and cur[tok] is not None:
                    raise ValueError(f"{format_key(tuple(path + [tok]))} is {_show(cur[tok])}, "
                                     "not a mapping or list")
                cur[tok] = {}
            path.append(tok)
        elif isinstance(cur, list):
            if isinstance(tok, str) and re.fullmatch(r"-?\d+", tok):
                tok = int(tok)
            if isinstance(tok, int):
                if not -len(cur) <= tok < len(cur):
                    raise ValueError(f"index [{tok}] out of range: {where} has {len(cur)} item(s)")
                idx = tok % len(cur)
            else:
                names = [it.get("name") for it in cur if isinstance(it, dict)]
                if tok not in names:
                    raise ValueError(f"{where} has no item named {tok!r} "
                                     f"(names: {', '.join(str(n) for n in names if n is not None)})")
                idx = names.index(tok)
            if last:
                cur[idx] = value
            path.append(idx)
        else:
            raise ValueError(f"{where} is {_show(cur)}, not a mapping or list")
        if not last:
            cur = cur[path[-1]]
    return tuple(path)


# ============================================================================ loading


class _Context:
    """What an error needs to be placed: file, line map, override attribution."""

    def __init__(self, source: str, lines: dict[tuple, int], overrides: list[tuple[tuple, str]]) -> None:
        self.source = source
        self.lines = lines
        self.overrides = overrides

    def line(self, path: tuple) -> int | None:
        p = tuple(path)
        while p not in self.lines and p:
            p = p[:-1]
        return self.lines.get(p)

    def error(self, path: tuple, reason: str) -> ScenarioError:
        path = tuple(path)
        for opath, spec in reversed(self.overrides):
            # the override set this value, or created the key the error is about
            if path[: len(opath)] == opath or (
                    path and opath[: len(path)] == path and path not in self.lines):
                return ScenarioError(self.source, format_key(path), None, reason, override=spec)
        return ScenarioError(self.source, format_key(path), self.line(path), reason)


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
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "", None, "scenario file does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", None, f"cannot read the scenario file: {exc}") from None
    return parse_scenario(text, str(path), overrides, base_dir=p.parent)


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
            data = yaml.load(f.read_text(encoding="utf-8"), Loader=_Loader)
        except (yaml.YAMLError, OSError, UnicodeDecodeError, ValueError) as exc:
            out.append((f.stem, f"(unreadable: {type(exc).__name__})"))
            continue
        if not isinstance(data, dict):
            out.append((f.stem, "(not a scenario mapping)"))
            continue
        name = data.get("name", f.stem)
        desc = data.get("description", "")
        out.append((str(name), " ".join(str(desc).split())))
    return out


# ============================================================================ the model


def _resolve_model(model: str, base_dir: Path) -> Path:
    if model in BUILTIN_MODELS:
        return BUILTIN_MODELS[model]
    p = Path(model)
    return p if p.is_absolute() else base_dir / p


def _compile(model_path: Path, obstacles: typing.Sequence[Any]) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(model_path))
    for ob in obstacles:
        g = spec.worldbody.add_geom()
        g.name = ob.name
        g.contype = 1
        g.conaffinity = 1
        g.rgba = list(ob.rgba)
        if ob.type == "sphere":
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [ob.radius, 0.0, 0.0]
            g.pos = list(ob.pos)
        elif ob.type in ("capsule", "cylinder"):
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE if ob.type == "capsule" else mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [ob.radius, 0.0, 0.0]
            g.fromto = list(ob.from_) + list(ob.to)
        else:
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = list(ob.size)
            g.pos = list(ob.pos)
            quat = np.zeros(4)
            mujoco.mju_euler2Quat(quat, np.radians(ob.euler_deg), "xyz")
            g.quat = quat
    return spec.compile()


def _moving_geoms(m: mujoco.MjModel) -> list[int]:
    def moves(body: int) -> bool:
        while body > 0:
            if m.body_jntnum[body] > 0:
                return True
            body = int(m.body_parentid[body])
        return False
    return [g for g in range(m.ngeom) if moves(int(m.geom_bodyid[g]))]


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(n)]


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}°"


# ============================================================================ semantic checks


class _Checker:
    """Checks that need the model or several keys at once; fills the scenario's derived data."""

    def __init__(self, sc: Scenario, data: dict, ctx: _Context, base_dir: Path) -> None:
        self.sc, self.data, self.ctx, self.base_dir = sc, data, ctx, base_dir

    def fail(self, *path: Any, reason: str) -> ScenarioError:
        return self.ctx.error(tuple(path), reason)

    def run(self) -> None:
        sc = self.sc
        m = self.model()
        self.m = m
        self.joint_names = _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
        sc._joint_index = {n: int(m.jnt_qposadr[j]) for j, n in enumerate(self.joint_names) if n}
        self.q_lo = m.jnt_range[:, 0].copy()
        self.q_hi = m.jnt_range[:, 1].copy()
        self.limited = m.jnt_limited.astype(bool)
        self.facts = ModelFacts.of(m)
        self.tasks()
        self.stack_and_events()
        self.avoidance()
        self.plant()
        self.initial()
        self.obstacles()

    # ------------------------------------------------------------ model
    def model(self) -> mujoco.MjModel:
        sc = self.sc
        path = _resolve_model(sc.model, self.base_dir)
        sc._model_path = path
        if not path.is_file():
            raise self.fail("model", reason=f"model file {path} does not exist "
                            f"(use 'panda' or a path relative to the scenario file)")
        try:
            m = mujoco.MjSpec.from_file(str(path)).compile()
        except Exception as exc:  # mujoco reports parse and compile errors as ValueError
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise self.fail("model", reason=f"model file {path} does not load: {first}") from None
        if m.nq != m.nv or m.nu != m.nv or m.nv == 0:
            raise self.fail("model", reason=f"model file {path} is not a fixed-base arm with one motor "
                            f"per hinge/slide joint (nq={m.nq}, nv={m.nv}, nu={m.nu})")
        geoms = set(_names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom))
        seen: dict[str, int] = {}
        for i, ob in enumerate(sc.obstacles):
            if ob.name in geoms:
                raise self.fail("obstacles", i, "name",
                                reason=f"{ob.name!r} is already a geom of the model")
            if ob.name in seen:
                raise self.fail("obstacles", i, "name",
                                reason=f"duplicate obstacle name {ob.name!r} (also obstacles[{seen[ob.name]}])")
            seen[ob.name] = i
            if ob.type in ("capsule", "cylinder") and np.allclose(ob.from_, ob.to, atol=1e-9, rtol=0):
                raise self.fail("obstacles", i, "to", reason="must differ from 'from' (zero length)")
        if sc.obstacles:
            try:
                m = _compile(path, sc.obstacles)
            except Exception as exc:
                raise self.fail("obstacles", reason=f"the model does not compile with the obstacles: "
                                f"{str(exc).strip().splitlines()[0] if str(exc).strip() else exc}") from None
        return m

    # ------------------------------------------------------------ tasks
    def tasks(self) -> None:
        """Names, then each task type's own model-dependent checks (its spec's ``shape``)."""
        sc = self.sc
        seen: dict[str, int] = {}
        self.dims: dict[str, int] = {}
        for i, t in enumerate(sc.tasks):
            if t.name in seen:
                raise self.fail("tasks", i, "name",
                                reason=f"duplicate task name {t.name!r} (also tasks[{seen[t.name]}])")
            seen[t.name] = i
            try:
                shape = t.shape(self.facts)
            except SpecProblem as p:
                raise self.fail("tasks", i, *p.path, reason=p.reason) from None
            self.dims[t.name] = shape.dim
            for gname in ("kp", "kd"):
                g = getattr(t, gname)
                if isinstance(g, list) and len(g) not in (1, shape.gain_dim):
                    raise self.fail("tasks", i, gname,
                                    reason=f"needs one value or {shape.gain_dim} values (got {len(g)})")
            self.trajectory(i, t, shape.trajectory_dim)
            if shape.target_joints is not None:
                self.target(i, t, shape.target_joints)

    def trajectory(self, i: int, t: Any, dim: int) -> None:
        tr = t.trajectory
        if t.trajectories is not None and tr.type not in t.trajectories:
            raise self.fail("tasks", i, "trajectory", "type", reason=f"{t.type} tasks follow "
                            f"{', '.join(t.trajectories)} trajectories (got {_show(tr.type)})")
        try:
            tr.check(dim, angular=t.angular, task=t.name, task_type=t.type)
        except SpecProblem as p:
            raise self.fail("tasks", i, "trajectory", *p.path, reason=p.reason) from None

    def target(self, i: int, t: Any, idx: tuple[int, ...]) -> None:
        if t.target is not None and t.target_deg is not None:
            raise self.fail("tasks", i, "target_deg", reason="give target or target_deg, not both")
        key = "target" if t.target is not None else "target_deg" if t.target_deg is not None else None
        if key is None:
            return
        vals = getattr(t, key)
        if len(vals) != len(idx):
            raise self.fail("tasks", i, key, reason=f"needs {len(idx)} value(s) (got {len(vals)})")
        for k, (j, x) in enumerate(zip(idx, vals)):
            q = math.radians(x) if key == "target_deg" else x
            if self.limited[j] and not self.q_lo[j] <= q <= self.q_hi[j]:
                raise self.fail("tasks", i, key, k, reason=f"{self.joint_names[j]} = {_deg(q)} is outside "
                                f"its range [{_deg(self.q_lo[j])}, {_deg(self.q_hi[j])}]")

    # ------------------------------------------------------------ stack and events
    def check_stack(self, stack: list[str], *path: Any) -> None:
        known = [t.name for t in self.sc.tasks]
        seen: dict[str, int] = {}
        for k, name in enumerate(stack):
            if name not in known:
                raise self.fail(*path, k, reason=_unknown("task", name, known).replace("the model has", "tasks"))
            if name in seen:
                raise self.fail(*path, k, reason=f"task {name!r} appears twice (also {format_key(path)}[{seen[name]}])")
            seen[name] = k

    def stack_and_events(self) -> None:
        sc = self.sc
        known = [t.name for t in sc.tasks]
        self.check_stack(sc.stack, "stack")
        cur = list(sc.stack)
        prev_t, prev_end, prev_i = -math.inf, -math.inf, -1
        for i, ev in enumerate(sc.events):
            base = ("events", i)
            kinds = [k for k in EVENT_KINDS if getattr(ev, k) is not None]
            if not kinds:
                raise self.fail(*base, reason=f"needs one of {', '.join(EVENT_KINDS)}")
            if len(kinds) > 1:
                raise self.fail(*base, kinds[1], reason=f"one change per event: {kinds[0]!r} and "
                                f"{kinds[1]!r} are both given")
            kind = kinds[0]
            if ev.level is not None and kind != "insert":
                raise self.fail(*base, "level", reason="'level' goes with 'insert' only")
            if ev.with_ is not None and kind != "replace":
                raise self.fail(*base, "with", reason="'with' goes with 'replace' only")
            if kind == "replace" and ev.with_ is None:
                raise self.fail(*base, "with", reason="required key is missing (the task that replaces "
                                f"{ev.replace!r})")
            strategy = ev.strategy or sc.controller.strategy
            if ev.duration <= 0 and strategy != "abrupt":
                raise self.fail(*base, "duration", reason=f"must be > 0 for a {strategy} transition "
                                f"(got {_show(ev.duration)}); only strategy abrupt allows 0")
            if ev.t < prev_t:
                raise self.fail(*base, "t", reason=f"events must be in time order (t {ev.t:g} < "
                                f"t {prev_t:g} of events[{prev_i}])")
            if ev.t < prev_end - _EPS:
                raise self.fail(*base, "t", reason=f"overlaps events[{prev_i}] ({prev_t:g} s to "
                                f"{prev_end:g} s): the controller runs one transition at a time, "
                                f"so start at {prev_end:g} s or later")
            prev_t, prev_end, prev_i = ev.t, ev.t + ev.duration, i
            at = f"at t={ev.t:g} s the stack is [{', '.join(cur)}]"
            if kind == "stack":
                self.check_stack(ev.stack, *base, "stack")
                if list(ev.stack) == cur:
                    raise self.fail(*base, "stack", reason=f"changes nothing: {at}")
                new = list(ev.stack)
            else:
                try:
                    new = stack_edits.apply(kind, cur, ev.edit_args, known=known)
                except stack_edits.StackEditError as e:
                    raise self.fail(*base, *e.key, reason=e.reason + (f": {at}" if e.about_stack
                                                                      else "")) from None
            cur = new

    # ------------------------------------------------------------ avoidance
    def avoidance(self) -> None:
        """Each registered avoidance kind's own checks (its spec's ``check``)."""
        sc = self.sc
        ctx = AvoidanceContext(self.m, self.facts, sc.tasks, sc.obstacle_names)
        for key in AVOIDANCE_KINDS:
            spec = getattr(sc.avoidance, key)
            if spec is None:
                continue
            try:
                spec.check(ctx)
            except SpecProblem as p:
                raise self.fail("avoidance", key, *p.path, reason=p.reason) from None
        jl = sc.avoidance.joint_limits
        self.soft = jl.soft_limits(ctx) if jl is not None and jl.enabled else None

    def plant(self) -> None:
        m = self.m
        bodies = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
        for i, push in enumerate(self.sc.plant.pushes):
            if push.body not in bodies or push.body == "world":
                raise self.fail("plant", "pushes", i, "body",
                                reason=_unknown("body", push.body, [b for b in bodies if b != "world"]))

    # ------------------------------------------------------------ initial configuration
    def initial(self) -> None:
        sc, m = self.sc, self.m
        ini = sc.initial
        given = [k for k in ("keyframe", "q", "q_deg") if getattr(ini, k) is not None]
        if not given:
            raise self.fail("initial", reason="needs one of keyframe, q (rad), q_deg (degrees)")
        if len(given) > 1:
            raise self.fail("initial", given[1], reason=f"give one of keyframe, q, q_deg "
                            f"({given[0]!r} is given too)")
        key = given[0]
        if key == "keyframe":
            keys = _names(m, mujoco.mjtObj.mjOBJ_KEY, m.nkey)
            if ini.keyframe not in keys:
                raise self.fail("initial", "keyframe", reason=_unknown("keyframe", ini.keyframe, keys))
            q = m.key_qpos[keys.index(ini.keyframe)].copy()
        else:
            vals = getattr(ini, key)
            if len(vals) != m.nq:
                raise self.fail("initial", key, reason=f"needs {m.nq} values (got {len(vals)})")
            q = np.radians(vals) if key == "q_deg" else np.asarray(vals, dtype=float)
        for j in range(m.nq):
            if self.limited[j] and not self.q_lo[j] <= q[j] <= self.q_hi[j]:
                raise self.fail("initial", key, j, reason=f"{self.joint_names[j]} = {_deg(q[j])} is outside "
                                f"its range [{_deg(self.q_lo[j])}, {_deg(self.q_hi[j])}]")
            if self.soft is not None:
                lo, hi = self.soft
                if not lo[j] <= q[j] <= hi[j]:
                    raise self.fail("initial", key, j, reason=f"{self.joint_names[j]} = {_deg(q[j])} is "
                                    f"outside its soft limits [{_deg(lo[j])}, {_deg(hi[j])}] "
                                    "(avoidance.joint_limits)")
        sc._q0 = q

    def obstacles(self) -> None:
        sc, m = self.sc, self.m
        if not sc.obstacles:
            return
        d = mujoco.MjData(m)
        d.qpos[:] = sc._q0
        mujoco.mj_forward(m, d)
        geoms = _names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom)
        arm = _moving_geoms(m)
        fromto = np.zeros(6)
        for i, ob in enumerate(sc.obstacles):
            g_ob = geoms.index(ob.name)
            worst = (math.inf, "")
            for g in arm:
                dist = mujoco.mj_geomDistance(m, d, g, g_ob, 0.01, fromto)
                if dist < worst[0]:
                    worst = (dist, geoms[g])
            if worst[0] <= 0.0:
                raise self.fail("obstacles", i, reason=f"obstacle {ob.name!r} intersects the arm geom "
                                f"{worst[1]!r} at the initial configuration (distance {worst[0]:.3f} m)")


__all__ = [
    "Scenario", "ScenarioError", "load_scenario", "parse_scenario", "list_scenarios",
    "resolve_scenario", "format_key", "SCENARIOS_DIR",
]
