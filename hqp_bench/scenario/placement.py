"""Where an error is: pydantic's structured errors (``type``, ``loc``, ``ctx``) turned into the
key path into the raw data and a one-line reason, read off the schema that produced them; and
the file, line map and ``--set`` attribution an error is placed with (:class:`_Context`).
"""

from __future__ import annotations

import difflib
import types
import typing
from typing import Annotated, Any, Union

from pydantic import BaseModel

from hqp_bench.scenario.errors import ScenarioError, format_key
from hqp_bench.scenario.schema import Scenario
from hqp_bench.spec_base import show as _show
from hqp_bench.spec_base import type_tags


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


# pydantic error type -> reason: ``{got}`` the value given, other names from the error's context
_REASONS = {
    "greater_than": "must be > {gt} (got {got})",
    "greater_than_equal": "must be >= {ge} (got {got})",
    "less_than": "must be < {lt} (got {got})",
    "less_than_equal": "must be <= {le} (got {got})",
    "finite_number": "must be a finite number (got {got})",
    **dict.fromkeys(("float_type", "float_parsing"), "must be a number (got {got})"),
    **dict.fromkeys(("int_type", "int_parsing", "int_from_float"), "must be an integer (got {got})"),
    **dict.fromkeys(("bool_type", "bool_parsing"), "must be true or false (got {got})"),
    "string_type": "must be a string (got {got})",
    **dict.fromkeys(("list_type", "tuple_type"), "must be a list (got {got})"),
    **dict.fromkeys(("dict_type", "model_type", "model_attributes_type", "mapping_type"),
                    "must be a mapping (got {got})"),
    "invalid_key": "keys must be strings (got {got})",
    "too_long": "needs at most {max_length} items (got {actual_length})",
    "literal_error": "must be one of {expected} (got {got})",
    "string_pattern_mismatch": "must match {pattern} (got {got})",
}


class _ErrorContext(dict):
    """An error's context for a reason template; a name it lacks reads as None."""

    def __missing__(self, key: str) -> None:
        return None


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
    big = err.get("input")
    if t in ("float_type", "float_parsing", "finite_number") and isinstance(big, int) \
            and not isinstance(big, bool) and abs(big) > 1.7e308:  # not "must be a number"
        return f"is too large for a number (got {_show(big)}; at most 1.8e308)"
    template = _REASONS.get(t)
    if template is not None:
        return template.format_map(_ErrorContext(ctx, got=got))
    if t == "too_short":
        n = ctx.get("min_length")
        return "must not be empty" if n == 1 else f"needs at least {n} items (got {ctx.get('actual_length')})"
    if t == "value_error":
        return str(err["msg"]).removeprefix("Value error, ")
    if t in ("vector_length", "gain", "bound"):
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
        known = path  # the deepest part of the path that is in the file
        while known and known not in self.lines:
            known = known[:-1]
        for opath, spec in reversed(self.overrides):
            # the override set this value, or created the key the error is about
            if path[: len(opath)] == opath or (
                    path and opath[: len(path)] == path and path not in self.lines):
                return ScenarioError(self.source, format_key(path), None, reason, override=spec)
            # a key the file does not have (a default) in a section the override set or made:
            # the override's value is what the default clashes with, not the file's line
            common = next((k for k, (a, b) in enumerate(zip(path, opath)) if a != b),
                          min(len(path), len(opath)))
            if path not in self.lines and common >= max(1, len(known)):
                return ScenarioError(self.source, format_key(path), None, reason, override=spec)
        return ScenarioError(self.source, format_key(path), self.line(path), reason)
