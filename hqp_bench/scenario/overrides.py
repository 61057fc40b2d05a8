"""``--set KEY.PATH=VALUE``: the key path (``tasks[0].kp``, ``tasks.ee.kp``) and its value (YAML,
the scenario files' dialect), applied to the raw data before validation.
"""

from __future__ import annotations

import re
from typing import Any

from hqp_bench.scenario.errors import ScenarioError, format_key
from hqp_bench.spec_base import show as _show
from hqp_bench.scenario.yaml_lines import load_yaml_value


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
    except ScenarioError as exc:  # syntax, alias bombs, recursive aliases, depth
        raise ValueError(f"value is not valid YAML: {exc.reason}") from None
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
