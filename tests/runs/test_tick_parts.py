"""The loop tick's parts (:mod:`hqp_bench.runs.tick_parts`): the timed plant changes nothing
of the run, and each part's times are per tick and add up to the loop tick."""

from __future__ import annotations

import numpy as np

from hqp_bench.runs.sim import run
from hqp_bench.runs.tick_parts import PARTS, TimedPlant, parts_line, tick_parts
from hqp_bench.scenario.build import build
from hqp_bench.scenario.loading import load_scenario, resolve_scenario


def _built():
    return build(load_scenario(resolve_scenario("swap3"), []))


def test_the_timed_plant_gives_the_same_run_and_one_time_per_call():
    plain = _built()
    ref = run(plain.plant, plain.controller, 0.1, ee_task=plain.ee_task)
    timed_built = _built()
    timed = TimedPlant(timed_built.plant)
    tr = run(timed, timed_built.controller, 0.1, ee_task=timed_built.ee_task)
    assert np.array_equal(tr.tau, ref.tau) and np.array_equal(tr.q, ref.q)
    for name, times in timed.times.items():
        assert len(times) == tr.n_ticks == 200, name
        assert all(t > 0 for t in times), name
    # attributes pass through to the wrapped plant
    assert timed.dt == timed_built.plant.dt and timed.applied is timed_built.plant.applied


def test_tick_parts_reports_every_part_and_the_rest_is_what_is_left():
    parts = tick_parts("swap3", 0.1)
    assert parts["ticks"] == 199 and parts["rtf"] > 0
    for name in PARTS:
        assert np.isfinite(parts[f"{name}_p50_us"]), name
    assert parts["controller_p50_us"] > 0 and parts["plant_step_p50_us"] > 0
    # the parts' medians are of per-tick values whose sum is the loop tick: their sum is near
    # the loop tick's median (not equal: medians do not add)
    total = sum(parts[f"{name}_p50_us"] for name in PARTS)
    assert 0.5 * parts["loop_p50_us"] < total < 2.0 * parts["loop_p50_us"]
    line = parts_line(parts)
    assert line.startswith("swap3's loop tick") and "plant.write" in line
