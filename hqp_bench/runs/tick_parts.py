"""Where a tick of the run loop goes: the plant's calls, the controller step and the rest.

:func:`tick_parts` runs a scenario through the loop of :func:`hqp_bench.runs.sim.run` itself,
with the plant behind :class:`TimedPlant`, which times each ``read``, ``write`` and ``step``
call and passes everything else through. Per tick the loop's own ``loop_time`` and the
controller's ``solve_time`` are in the trace; what is left of the loop tick after the plant's
calls and the controller step is the loop's own share: the trace record, the end-effector
diagnostics and the Python loop around them. ``hqp-bench bench`` prints the medians beside the
C floor of a tick (issue 35: what stands between the loop and the floor). Figures only.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hqp_bench.model.plant import JointState, Plant

#: the parts of a loop tick, in the order the loop runs them
PARTS = ("plant_read", "controller", "plant_write", "plant_step", "loop_rest")


class TimedPlant:
    """A :class:`~hqp_bench.model.plant.Plant` that times each ``read``, ``write`` and ``step``
    of the plant it wraps (seconds, one entry per call, in ``times``); every other attribute
    is the wrapped plant's."""

    def __init__(self, plant: Plant) -> None:
        self._plant = plant
        self.times: dict[str, list[float]] = {"plant_read": [], "plant_write": [],
                                              "plant_step": []}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def read(self) -> JointState:
        t0 = time.perf_counter()
        state = self._plant.read()
        self.times["plant_read"].append(time.perf_counter() - t0)
        return state

    def write(self, tau: np.ndarray) -> None:
        t0 = time.perf_counter()
        self._plant.write(tau)
        self.times["plant_write"].append(time.perf_counter() - t0)

    def step(self) -> None:
        t0 = time.perf_counter()
        self._plant.step()
        self.times["plant_step"].append(time.perf_counter() - t0)


def tick_parts(scenario: str = "swap3", duration: float = 8.0,
               overrides: tuple[str, ...] = ()) -> dict:
    """``duration`` s of ``scenario`` (no recording) through the run loop with a
    :class:`TimedPlant`: per part of :data:`PARTS` and for the whole loop tick (``loop``) the
    median over the ticks in µs (``<part>_p50_us``), and ``rtf``. ``loop_rest`` is per tick
    the loop tick less the plant's calls and the controller step. The first tick (the
    controller's start) is left out."""
    from hqp_bench.runs.sim import run
    from hqp_bench.scenario.build import build
    from hqp_bench.scenario.loading import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario(scenario), list(overrides))
    built = build(sc)
    plant = TimedPlant(built.plant)
    trace = run(plant, built.controller, duration, ee_task=built.ee_task)
    if trace.error:
        raise RuntimeError(f"tick_parts: {scenario}: {trace.error}")
    n = trace.n_ticks
    parts = {name: np.asarray(plant.times[name][:n]) for name in plant.times}
    parts["controller"] = trace.solve_time[:n]
    loop = trace.loop_time[:n]
    parts["loop_rest"] = loop - sum(parts[name] for name in PARTS if name != "loop_rest")
    out: dict = {"scenario": scenario, "ticks": n - 1,
                 "rtf": n * trace.dt / trace.wall_time if trace.wall_time > 0 else float("nan")}
    for name in PARTS:
        out[f"{name}_p50_us"] = float(np.median(parts[name][1:])) * 1e6
    out["loop_p50_us"] = float(np.median(loop[1:])) * 1e6
    return out


def parts_line(parts: dict) -> str:
    """One line of :func:`tick_parts`'s medians: the loop tick and what it is made of."""
    named = {"plant_read": "plant.read", "controller": "controller", "plant_write": "plant.write",
             "plant_step": "plant.step", "loop_rest": "the rest (trace record, diagnostics, loop)"}
    body = " + ".join(f"{named[p]} {parts[f'{p}_p50_us']:.1f}" for p in PARTS)
    return (f"{parts['scenario']}'s loop tick (no recording, medians, µs): "
            f"{parts['loop_p50_us']:.1f} ≈ {body}; RTF {parts['rtf']:.2f}")


__all__ = ["PARTS", "TimedPlant", "parts_line", "tick_parts"]
