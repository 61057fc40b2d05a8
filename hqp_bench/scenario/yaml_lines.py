"""YAML with lines: the scenario files' dialect (PyYAML's safe loader with YAML 1.2 numbers) and
a parse that records the 1-based line of every mapping key and sequence item.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from hqp_bench.scenario.errors import ScenarioError, format_key
from hqp_bench.spec_base import show as _show


_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MAX_NODES = 200_000  # guards against alias bombs
#: the deepest nesting of mappings and sequences read (the scenarios nest 5 levels; PyYAML's
#: composer recurses per level, so a 900-level document would end in a RecursionError)
MAX_DEPTH = 64


class _TooDeep(Exception):
    def __init__(self, mark: yaml.Mark) -> None:
        self.mark = mark


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 numbers; :func:`_parse_yaml` builds the data itself
    to record lines.

    PyYAML follows YAML 1.1, where a float needs a dot and a signed exponent, so ``1e7`` and
    ``2.5e3`` were strings. The YAML 1.2 core schema's exponent forms (``1e7``, ``1E-3``,
    ``.5e3``, ``2.e+4``) resolve to floats here; everything else stays as PyYAML reads it
    (why not ruamel.yaml: docs/scenarios.md, "YAML dialect").

    Nesting deeper than :data:`MAX_DEPTH` stops the composer (:class:`_TooDeep`) before its
    recursion can reach Python's limit.
    """

    _depth = 0

    def compose_node(self, parent, index):  # noqa: D102 - PyYAML's composer, depth-guarded
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _TooDeep(self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_Loader.add_implicit_resolver(  # copies SafeLoader's table for _Loader first; SafeLoader unchanged
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))


def load_yaml_value(text: str, source: str = "<value>") -> Any:
    """One YAML value (a ``--set`` value) read with the scenario files' dialect and the same
    guards as a file (node count after aliases, recursive aliases, depth); a problem is a
    :class:`ScenarioError` of ``source``."""
    return _parse_yaml(text, source)[0]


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
    except _TooDeep as exc:
        raise ScenarioError(source, "", exc.mark.line + 1, f"YAML nested deeper than {MAX_DEPTH} "
                            "levels (mappings and lists inside each other)") from None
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


__all__ = ["load_yaml_value"]
