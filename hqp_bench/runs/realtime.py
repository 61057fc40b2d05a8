"""Deadlines as the drives see them: wall-clock pacing and the hold-previous-torque rule.

In a realtime run (``hqp-bench run --realtime``, ``controller.realtime: true``) tick ``j`` is
*released* at wall time ``r_j = r_0 + j dt``; the controller step released then reads the state
of tick ``j`` and has until ``r_j + dt`` (its deadline, 0.5 ms) to deliver a torque. Over each
tick the drives apply the newest torque that reached them by that tick's deadline, and hold the
previous one when none did, as an EtherCAT slave does. The controller is one thread
synchronised to the bus cycle: a step that overruns occupies the ticks it runs into, and the
next step is released at the first tick after it finished. See docs/plant.md for the model
worked through (a step of 1.3 ms), and :func:`ticks_late`.

A :class:`Pacing` says when steps are released and how long a step counts as having taken:
:class:`WallClock` paces at real time and measures; :class:`InjectedTimes` does not wait and
returns given durations, so the rule is testable exactly, without timing.
"""

from __future__ import annotations

import time
from typing import Callable, Mapping, Protocol, Sequence


def ticks_late(duration: float, dt: float) -> int:
    """How many ticks after its own the torque of a step that took ``duration`` seconds
    (from its release) first drives the plant: 0 if ``duration <= dt`` (on time), else
    ``ceil(duration / dt) - 1``. A step of 1.3 ms at dt = 0.5 ms: 2 (its torque reaches the
    drives before the deadline of the second tick after its own, at 1.5 ms).

    Durations are compared in whole nanoseconds, so ``1.0 ms`` is exactly two ticks of 0.5 ms.
    """
    d, p = round(duration * 1e9), round(dt * 1e9)
    if d <= p:
        return 0
    return -(-d // p) - 1


class Pacing(Protocol):
    """When controller steps are released, and how long each counts as taking."""

    def release(self, tick: int) -> int:
        """Wait for the release of ``tick`` and return the tick actually released: ``tick``,
        or a later one if the controller woke up after later ticks had begun (the ticks in
        between get no controller step; the drives hold)."""

    def step_time(self, tick: int, solve_time: float) -> float:
        """Seconds from the release of ``tick`` until its step was done (the step itself took
        ``solve_time`` of wall clock)."""


class WallClock:
    """Real-time pacing at ``dt``: tick ``j`` is released at ``r_j = r_0 + j dt``.

    The bus starts cycling when the first torque is ready, as drives are enabled only with a
    valid command: the first step is therefore on time by definition and the next tick is
    released the moment it finished (its one-off costs, cold caches or a JIT's first call, do
    not leave the arm on zero torque). From then on the release times are fixed.

    Waiting: sleep until ``spin`` seconds before the release, then spin. A controller that
    wakes up late (the OS ran something else) starts with the newest tick that has begun, as
    a loop synchronised to the bus does; the ticks it slept through get no step.

    What counts against a deadline is what the drives would see: how late the controller woke
    up after its tick's release plus the wall-clock time of ``Controller.step``. The
    simulator's own work (``mj_step``, recording the row, the hand-off to listeners) is not
    counted; it only delays the next wake-up when a step left it too little of its tick.
    """

    def __init__(self, dt: float, spin: float = 200e-6,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.dt, self.spin, self.clock = float(dt), float(spin), clock
        self.t0: float | None = None  # r_0
        self.wake_late = 0.0  # of the last release
        self.woke_late: list[float] = []  # every release's lateness (s), for diagnostics

    def release(self, tick: int) -> int:
        if self.t0 is None:
            return tick  # the first step runs when the loop starts
        target = self.t0 + tick * self.dt
        now = self.clock()
        if target - now > self.spin:
            time.sleep(target - now - self.spin)
            now = self.clock()
        while now < target:
            now = self.clock()
        cur = max(tick, int((now - self.t0) // self.dt))
        self.wake_late = now - (self.t0 + cur * self.dt)
        self.woke_late.append(now - target)
        return cur

    def step_time(self, tick: int, solve_time: float) -> float:
        if self.t0 is None:  # the first step: the bus starts now, r_{tick+1} = now
            self.t0 = self.clock() - (tick + 1) * self.dt
            return 0.0
        return self.wake_late + solve_time


class InjectedTimes:
    """Step times given in advance (tests, what-if studies): ``times`` is a mapping or sequence
    indexed by tick, or a function ``tick -> seconds`` (from the tick's release); ticks it does
    not cover take ``default``. Every release is on time; ``wake`` optionally maps a tick to the later
    tick the controller wakes up in instead (a descheduled controller)."""

    def __init__(self, times: Mapping[int, float] | Sequence[float] | Callable[[int], float],
                 default: float = 0.0, wake: dict[int, int] | None = None) -> None:
        self.times, self.default = times, float(default)
        self.wake = dict(wake or {})
        self.released: list[int] = []  # ticks on which a step was released, in order

    def release(self, tick: int) -> int:
        cur = max(tick, self.wake.get(tick, tick))
        self.released.append(cur)
        return cur

    def step_time(self, tick: int, solve_time: float) -> float:
        if callable(self.times):
            return float(self.times(tick))
        if isinstance(self.times, Mapping):
            return float(self.times.get(tick, self.default))
        return float(self.times[tick]) if tick < len(self.times) else self.default


def default_pacing(realtime: bool, dt: float) -> Pacing | None:
    """The pacing of a run: wall clock if ``realtime``, else none (the unpaced simulation)."""
    return WallClock(dt) if realtime else None


__all__ = ["ticks_late", "Pacing", "WallClock", "InjectedTimes", "default_pacing"]
