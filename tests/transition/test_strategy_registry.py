"""Transition strategies are a registry (hqp_bench.transition.strategies): a strategy is one
class that names the cascades a transition tick solves and how their solutions combine."""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import pytest

from hqp_bench.scenario.build import build
from hqp_bench.scenario.loading import load_scenario, resolve_scenario
from hqp_bench.transition.specs import Spec
from hqp_bench.transition.strategies import (STRATEGIES, STRATEGY_REGISTRY, Strategy,
                                             register_strategy, strategy)


def test_the_built_in_strategies_in_their_order() -> None:
    assert STRATEGIES == ("continuous", "abrupt", "interpolate", "jarquin", "idv", "weighted")
    assert strategy("abrupt").instant and not strategy("continuous").instant
    with pytest.raises(ValueError, match="unknown strategy 'nope'; choose one of"):
        strategy("nope")


class _HoldOld(Strategy):
    """The old stack until the change ends (one root)."""

    name = "test-hold-old"

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (old,)


class _FirstOfTwo(Strategy):
    """The old and the new stack solved, the old one's solution taken (two roots)."""

    name = "test-first-of-two"

    def roots(self, old: Spec, new: Spec, blended: Callable[[], Spec]) -> tuple[Spec, ...]:
        return (old, new)

    def combine(self, s: float, xs: Sequence[np.ndarray]) -> np.ndarray:
        return xs[0]


@pytest.fixture
def registered():
    for cls in (_HoldOld, _FirstOfTwo):
        register_strategy(cls)
    yield
    for cls in (_HoldOld, _FirstOfTwo):
        STRATEGY_REGISTRY.unregister(cls.name)


def _torques(name: str, core: str, ticks: int) -> np.ndarray:
    b = build(load_scenario(resolve_scenario("swap3"), [f"controller.core={core}"]))
    plant, ctrl = b.plant, b.controller
    for req in list(ctrl.schedule.queue):
        req.strategy = name  # every queued change carried out by this strategy
    out = []
    for _ in range(ticks):
        state = plant.read()
        step = ctrl.step(state.t, state.q, state.qd)
        assert step.ok and not step.fallback
        out.append(step.tau.copy())
        plant.write(step.tau)
        plant.step()
    return np.array(out)


@pytest.mark.parametrize("core", ["compiled", "reference"])
def test_a_registered_strategy_drives_the_controller(registered, core: str) -> None:
    """A strategy registered from outside is carried out on both cores; one root, or two roots
    combined, give the same command when they mean the same thing (the old stack)."""
    ticks = 400  # 0.2 s of swap3's first change (0-5 s)
    one = _torques("test-hold-old", core, ticks)
    two = _torques("test-first-of-two", core, ticks)
    np.testing.assert_allclose(two, one, rtol=0, atol=1e-9)
    # and it is not the paper's blend: the strategy made a difference
    paper = _torques("continuous", core, ticks)
    assert np.abs(paper - one).max() > 1e-3


def test_a_taken_name_is_refused_naming_both_strategies() -> None:
    """The registry is the one Registry class: another strategy under a taken name is refused
    with both classes named; the same class again is a no-op (its module imported twice)."""
    from hqp_bench.transition.strategies.continuous import Continuous

    class Impostor(Strategy):
        name = "continuous"

    with pytest.raises(ValueError, match=r"^transition strategy 'continuous' is registered twice "
                                         r"\(Continuous and Impostor\)$"):
        register_strategy(Impostor)
    before = STRATEGY_REGISTRY["continuous"]
    register_strategy(Continuous)
    assert STRATEGY_REGISTRY["continuous"] is before
