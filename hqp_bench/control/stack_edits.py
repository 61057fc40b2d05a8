"""The stack edits: insert, remove, replace and swap a task in a stack (highest priority first).

One implementation, used by the controller (``Controller.insert`` ...), by scenario validation
(which simulates the stack through the events) and by :mod:`hqp_bench.scenario.build` (which turns each
event into a controller request). An edit that does not apply raises :class:`StackEditError`,
naming the edit's argument at fault (``key``, as in the scenario's event: ``insert``, ``level``,
``with``, ``("swap", 1)``, ...) and a one-line reason; each caller adds where (the scenario:
``file:line: events[i].<key>: reason: at t=... s the stack is [...]``). Pure Python, no imports
of the controller or the QP code. The reserved task name (``AVOIDANCE_LEVEL``,
``reserved_name_problem``) is :mod:`hqp_bench.spec_base`'s, below the task types that check it;
the edits and the controller take it from here.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence

from hqp_bench.spec_base import AVOIDANCE_LEVEL, reserved_name_problem, unknown

__all__ = ["StackEditError", "EDITS", "apply", "insert", "remove", "replace", "swap",
           "AVOIDANCE_LEVEL", "reserved_name_problem"]


class StackEditError(ValueError):
    """An edit that does not apply. ``about_stack``: the reason depends on the current stack
    (the caller then shows it)."""

    def __init__(self, key: tuple, reason: str, stack: Sequence[str], about_stack: bool = True) -> None:
        self.key = tuple(key)
        self.reason = reason
        self.stack = list(stack)
        self.about_stack = about_stack
        super().__init__(f"{self.key[0]}: {reason}" +
                         (f": the stack is [{', '.join(self.stack)}]" if about_stack else ""))


def _known(name: str, known: Collection[str] | None, key: tuple, stack: Sequence[str]) -> None:
    if known is not None and name not in known:
        raise StackEditError(key, unknown("task", name, list(known)).replace("the model has", "tasks"),
                             stack, about_stack=False)


def insert(stack: Sequence[str], name: str, level: int = 0,
           known: Collection[str] | None = None) -> list[str]:
    """``stack`` with ``name`` at 0-based ``level`` (0: the top)."""
    _known(name, known, ("insert",), stack)
    if name in stack:
        raise StackEditError(("insert",), f"{name!r} is already in the stack", stack)
    if not 0 <= level <= len(stack):
        raise StackEditError(("level",), f"must be 0..{len(stack)} (got {level})", stack)
    return list(stack[:level]) + [name] + list(stack[level:])


def remove(stack: Sequence[str], name: str, known: Collection[str] | None = None) -> list[str]:
    """``stack`` without ``name``; never empty."""
    _known(name, known, ("remove",), stack)
    if name not in stack:
        raise StackEditError(("remove",), f"{name!r} is not in the stack", stack)
    if len(stack) == 1:
        raise StackEditError(("remove",), "would leave the stack empty", stack)
    return [x for x in stack if x != name]


def replace(stack: Sequence[str], old: str, new: str,
            known: Collection[str] | None = None) -> list[str]:
    """``stack`` with ``new`` at the level of ``old``."""
    _known(old, known, ("replace",), stack)
    if old not in stack:
        raise StackEditError(("replace",), f"{old!r} is not in the stack", stack)
    _known(new, known, ("with",), stack)
    if new in stack:
        raise StackEditError(("with",), f"{new!r} is already in the stack", stack)
    return [new if x == old else x for x in stack]


def swap(stack: Sequence[str], a: str, b: str, known: Collection[str] | None = None) -> list[str]:
    """``stack`` with the levels of ``a`` and ``b`` exchanged."""
    for k, name in enumerate((a, b)):
        _known(name, known, ("swap", k), stack)
        if name not in stack:
            raise StackEditError(("swap", k), f"{name!r} is not in the stack", stack)
    if a == b:
        raise StackEditError(("swap", 1), f"swaps {a!r} with itself", stack, about_stack=False)
    new = list(stack)
    i, j = new.index(a), new.index(b)
    new[i], new[j] = new[j], new[i]
    return new


#: the edits by the name of their scenario event key
EDITS: dict[str, Callable[..., list[str]]] = {"insert": insert, "remove": remove,
                                               "replace": replace, "swap": swap}


def apply(kind: str, stack: Sequence[str], args: Sequence, known: Collection[str] | None = None) -> list[str]:
    """The edit ``kind`` (a key of :data:`EDITS`) with its arguments, e.g.
    ``apply("insert", stack, ("fold", 0))``."""
    return EDITS[kind](stack, *args, known=known)
