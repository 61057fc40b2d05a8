"""The stack edits: one implementation for the controller, scenario validation and build."""

from __future__ import annotations

import itertools

import pytest

from hqp_bench.control import stack_edits
from hqp_bench.control.stack_edits import StackEditError

STACK = ("a", "b", "c")
KNOWN = ("a", "b", "c", "d")


def test_edits_against_list_operations():
    for level in range(4):
        ref = list(STACK)
        ref.insert(level, "d")
        assert stack_edits.insert(STACK, "d", level) == ref
    for name in STACK:
        assert stack_edits.remove(STACK, name) == [x for x in STACK if x != name]
        assert stack_edits.replace(STACK, name, "d") == [("d" if x == name else x) for x in STACK]
    for a, b in itertools.permutations(STACK, 2):
        new = stack_edits.swap(STACK, a, b)
        assert sorted(new) == sorted(STACK) and new.index(a) == STACK.index(b)
        assert new.index(b) == STACK.index(a)
    assert stack_edits.apply("swap", STACK, ("a", "c")) == ["c", "b", "a"]


@pytest.mark.parametrize("kind, args, key, reason", [
    ("insert", ("a", 0), ("insert",), "'a' is already in the stack"),
    ("insert", ("d", 4), ("level",), "must be 0..3 (got 4)"),
    ("insert", ("x", 0), ("insert",), "unknown task 'x'"),
    ("remove", ("d",), ("remove",), "'d' is not in the stack"),
    ("replace", ("d", "a"), ("replace",), "'d' is not in the stack"),
    ("replace", ("a", "b"), ("with",), "'b' is already in the stack"),
    ("replace", ("a", "dd"), ("with",), "unknown task 'dd'; did you mean 'd'?"),
    ("swap", ("a", "d"), ("swap", 1), "'d' is not in the stack"),
    ("swap", ("b", "b"), ("swap", 1), "swaps 'b' with itself"),
])
def test_an_edit_that_does_not_apply_names_its_argument(kind, args, key, reason):
    with pytest.raises(StackEditError) as e:
        stack_edits.apply(kind, STACK, args, known=KNOWN)
    assert e.value.key == key and e.value.reason.startswith(reason), (e.value.key, e.value.reason)
    assert isinstance(e.value, ValueError)


def test_removing_the_last_task_is_refused():
    with pytest.raises(StackEditError, match="would leave the stack empty"):
        stack_edits.remove(("a",), "a")


def test_the_reserved_name_is_one_rule():
    assert stack_edits.reserved_name_problem("avoidance") is not None
    assert stack_edits.reserved_name_problem("ee") is None
