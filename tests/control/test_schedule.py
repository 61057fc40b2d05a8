"""The controller's request schedule (hqp_bench.control.schedule): queued changes start when
the one before has ended, the stack switches exactly when β reaches its end, and the events say
what happened."""

from __future__ import annotations

import pytest

from hqp_bench.control.schedule import TransitionRequest, TransitionSchedule


def _check(stack, what):
    if not stack:
        raise ValueError(f"{what} is empty")


def test_a_queued_change_waits_for_the_running_one():
    sch = TransitionSchedule()
    events = []
    sch.queue.append(TransitionRequest(("b", "a"), start=0.0, duration=1.0, label="swap"))
    sch.queue.append(TransitionRequest(("a", "b"), start=0.5, duration=1.0, label="back"))
    assert sch.planned_stack(("a", "b")) == ("a", "b")
    stack = ("a", "b")
    s, stack = sch.advance(0.5, stack, events, _check)
    assert 0.0 < s < 1.0 and stack == ("a", "b") and sch.running.request.label == "swap"
    s, stack = sch.advance(1.0, stack, events, _check)  # the first ends, the second starts now
    assert stack == ("b", "a") and sch.running.request.label == "back" and s == 0.0
    assert sch.running.activation.start == 1.0  # not its own 0.5: delayed to the first's end
    s, stack = sch.advance(2.0, stack, events, _check)
    assert s == 0.0 and stack == ("a", "b") and sch.running is None
    assert [e.kind for e in events] == ["transition_start", "transition_end",
                                        "transition_start", "transition_end"]


def test_an_instant_strategy_switches_on_its_start_tick():
    sch = TransitionSchedule()
    events = []
    sch.queue.append(TransitionRequest(("b",), start=0.2, duration=5.0, strategy="abrupt",
                                       label="cut"))
    s, stack = sch.advance(0.1, ("a",), events, _check)
    assert (s, stack) == (0.0, ("a",)) and not events  # not yet
    s, stack = sch.advance(0.2, stack, events, _check)
    assert stack == ("b",) and sch.running is None
    kinds = [e.kind for e in events]
    assert kinds[0] == "transition_start" and kinds[-1] == "transition_end"
    assert "task_inserted" in kinds and "task_removed" in kinds


def test_a_request_checked_again_when_it_starts():
    sch = TransitionSchedule()
    sch.queue.append(TransitionRequest((), start=0.0, duration=1.0))
    with pytest.raises(ValueError, match="requested stack is empty"):
        sch.advance(0.0, ("a",), [], _check)
