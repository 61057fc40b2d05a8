"""β by name (``hqp_bench.transition.betas``): a tick program's specs (built from
:class:`BetaSlots`) are the specs of the tick's values (:class:`BetaValues`) with each reference
in place of its value, for every s, avoidance β and split β of the program's structure; a value
is no slot and a reference no value."""

from __future__ import annotations

import pytest

from hqp_bench.transition.betas import (ONE, ONE_MINUS_S, S, ZERO, Beta, BetaSlots, BetaValues,
                                        avoidance_beta, split_beta)
from hqp_bench.transition.plans import DEPART, TransitionPlan
from hqp_bench.transition.program import (FIRST_FREE, ONE_MINUS_S_SLOT, ONE_SLOT, S_SLOT,
                                          ZERO_SLOT, TickProgram)
from hqp_bench.transition.specs import (Entry, Spec, blended_spec, plain_spec, reference_weight,
                                        split_spec, with_group)
from hqp_bench.transition.strategies.idv import idv_spec


def _evaluated(spec: Spec, values: BetaValues) -> Spec:
    """``spec`` with each β reference replaced by its value."""
    def one(b):
        return values.beta(b) if isinstance(b, Beta) else b

    return tuple(Entry(e.task, tuple(one(b) for b in e.beta) if isinstance(e.beta, tuple)
                       else one(e.beta),
                       None if e.offset is None else _evaluated(e.offset, values), e.rows)
                 for e in spec)


def _slots_of(s: float, group: tuple[float, ...], split: tuple[float, ...]) -> BetaSlots:
    """The structure the controller's program key gives these values."""
    return BetaSlots(start=1.0 - s >= 1.0, avoidance_full=all(b >= 1.0 for b in group),
                     split_off=tuple(b <= 0.0 for b in split))


PLANS = [(["A", "B", "C"], ["B", "A", "C"]), (["A", "B"], ["X", "A", "B"]),
         (["X", "A", "B"], ["A", "B"]), (["A", "B", "C"], ["A", "X", "C"]),
         (["C", "B", "A"], ["A", "C", "B"])]
S_VALUES = [0.0, 1e-300, 1e-17, 0.1, 0.5, 0.9, 1.0 - 1e-16]


@pytest.mark.parametrize("old,new", PLANS)
@pytest.mark.parametrize("s", S_VALUES)
def test_a_programs_transition_specs_are_the_ticks_with_references(old, new, s):
    plan = TransitionPlan.build(old, new)
    values, slots = BetaValues(s), _slots_of(s, (), ())
    assert _evaluated(blended_spec(plan, slots), values) == blended_spec(plan, values)
    assert blended_spec(plan, values) == blended_spec(plan, s)  # a float s: BetaValues(s)
    assert _evaluated(idv_spec(plan, slots), values) == idv_spec(plan, values)


@pytest.mark.parametrize("old,new", PLANS)
def test_the_end_structure_is_the_specs_at_s_1(old, new):
    """``BetaSlots(end=True)``: the arriving tasks plain, the departing ones blended with the
    constant ZERO (1 - s at s = 1)."""
    plan = TransitionPlan.build(old, new)
    values, slots = BetaValues(1.0), BetaSlots(end=True)
    for build in (blended_spec, idv_spec):
        spec = build(plan, slots)
        assert _evaluated(spec, values) == build(plan, values)
        blended = {e.beta for e in spec if not e.plain}
        assert blended == ({ZERO} if DEPART in plan.kind.values() else set())


@pytest.mark.parametrize("group", [(), (1.0,), (1.0, 1.0), (0.0, 0.4), (1.0, 0.2, 0.7)])
@pytest.mark.parametrize("split_b", [(), (0.0,), (0.3,), (0.5, 0.0)])
def test_grouped_and_split_specs_are_the_ticks_with_references(group, split_b):
    plan = TransitionPlan.build(["A", "B", "C"], ["B", "A", "C"])
    names = ["A", "C"][:len(split_b)]
    split = {name: (1, 2, split_beta(j)) for j, name in enumerate(names)}
    s = 0.25
    values, slots = BetaValues(s, group, split_b), _slots_of(s, group, split_b)

    def spec(betas):
        old = split_spec(plain_spec(plan.old), split, betas)
        new = split_spec(plain_spec(plan.new), split, betas)
        body = split_spec(blended_spec(plan, betas, with_group("avoid", len(group), betas, old, old),
                                       with_group("avoid", len(group), betas, new, new)),
                          split, betas)
        return with_group("avoid", len(group), betas, old, body)

    assert _evaluated(spec(slots), values) == spec(values)


def test_the_reference_names_its_slot():
    """Each β reference is one slot of ``prm``: 1, s, 1 - s, then the avoidance rows', then
    the splits'; one beyond the program's rows or splits is refused."""
    prog = TickProgram([plain_spec(["A"])], {("task", "A"): 2}, {}, 3, 0, "avoid", 2, 1)
    assert [prog.slot(b) for b in (ONE, ZERO, S, ONE_MINUS_S)] == [ONE_SLOT, ZERO_SLOT, S_SLOT,
                                                                   ONE_MINUS_S_SLOT]
    assert prog.prm[ONE_SLOT] == 1.0 and prog.prm[ZERO_SLOT] == 0.0
    assert [prog.slot(avoidance_beta(i)) for i in range(2)] == [FIRST_FREE, FIRST_FREE + 1]
    assert prog.slot(split_beta(0)) == FIRST_FREE + 2 == prog.prm.size - 1
    for beyond in (avoidance_beta(2), split_beta(1)):
        with pytest.raises(ValueError, match="beyond the program's"):
            prog.slot(beyond, "A")


def test_a_value_is_no_slot_and_a_reference_no_value():
    plan = TransitionPlan.build(["A", "B"], ["B", "A"])
    blocks = {("task", "A"): 2, ("task", "B"): 2}
    with pytest.raises(TypeError, match=r"A: β 0\.25 is a value"):  # A departs: β = 1 - s
        TickProgram([blended_spec(plan, 0.75)], blocks, {}, 3, 0, "avoid", 0, 0)
    entry = blended_spec(plan, BetaSlots())[0]
    assert entry.beta is ONE_MINUS_S
    with pytest.raises(TypeError, match="holds references, not values"):
        reference_weight(entry, 1.0)
    group = with_group("avoid", 2, BetaSlots(), plain_spec(["A"]), plain_spec(["A"]))[0]
    with pytest.raises(TypeError, match="holds references, not values"):
        reference_weight(group, 1.0)
    assert reference_weight(Entry("avoid", (0.5, 1.0), plain_spec(["A"])), 0.25) == 0.25
    assert reference_weight(blended_spec(plan, 0.75)[0], 1.0) == 1.0 - (1.0 - 0.75)
