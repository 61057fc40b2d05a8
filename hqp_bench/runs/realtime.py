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

import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np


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
        self.misses = MissCauses()  # the loop counts each held tick's cause here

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
        self.misses = MissCauses()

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


@dataclass
class MissCauses:
    """Why the drives held the previous torque, tick by tick (counted by the paced loop):
    ``slept``: the controller woke up after the tick had begun, so the tick got no step;
    ``over_budget``: a step whose controller time alone was over the tick (``dt``);
    ``woke_late``: a step within the budget that still missed, because the controller woke up
    late by the rest of the tick."""

    slept: int = 0
    over_budget: int = 0
    woke_late: int = 0

    def add(self, slept: int = 0, step_late: int = 0, solve_time: float = 0.0,
            dt: float = 0.0) -> None:
        self.slept += slept
        if step_late:
            if solve_time > dt:
                self.over_budget += step_late
            else:
                self.woke_late += step_late

    @property
    def total(self) -> int:
        return self.slept + self.over_budget + self.woke_late


@dataclass(frozen=True)
class RealtimeReport:
    """What a paced run's deadlines say about the host (``run``'s summary, docs/plant.md):
    the share of held ticks and their causes, the wake-up lateness, the longest hold."""

    ticks: int
    missed: int
    causes: MissCauses
    wake_p50: float  # s, the controller's wake-up lateness after its tick's release
    wake_p99: float
    wake_max: float
    longest_hold: int  # ticks in a row on a held torque
    dt: float
    loadavg_1min: float = float("nan")
    cpus: int = 0

    @property
    def share(self) -> float:
        return self.missed / self.ticks if self.ticks else 0.0

    @property
    def can_pace(self) -> bool:
        """False when this host cannot pace the loop at 1/dt: 1 % of its wake-ups or more come
        a whole tick late, or 1 % of the ticks or more are held."""
        return self.wake_p99 < self.dt and self.share < 0.01

    def cause(self) -> str:
        """The main cause of the misses, in words."""
        c = self.causes
        if not self.missed:
            return "no miss"
        parts = sorted([(c.slept, "the controller woke up after its tick had begun (the OS ran "
                                  "something else)"),
                        (c.woke_late, "a late wake-up left the step too little of its tick"),
                        (c.over_budget, "the controller step itself took over the tick")],
                       reverse=True)
        return parts[0][1]

    def lines(self) -> list[str]:
        """The summary's lines: the share, the causes, the longest hold; a warning if the host
        cannot pace the loop."""
        c, ms = self.causes, 1e3
        load = (f"; host load {self.loadavg_1min:.1f}" if math.isfinite(self.loadavg_1min)
                else "") + (f" on {self.cpus} CPUs" if self.cpus and math.isfinite(
                    self.loadavg_1min) else "")
        out = [f"realtime: deadline missed on {self.share * 100:.2f} % of ticks ({self.missed} "
               f"of {self.ticks}); longest hold {self.longest_hold} ticks "
               f"({self.longest_hold * self.dt * ms:.1f} ms)",
               f"realtime causes: woke up after the tick began {c.slept} ticks, late wake-up "
               f"{c.woke_late}, controller over budget {c.over_budget}; wake-up lateness p50 "
               f"{self.wake_p50 * ms:.3f} / p99 {self.wake_p99 * ms:.3f} / max "
               f"{self.wake_max * ms:.1f} ms{load}"
               + (f"; mostly: {self.cause()}" if self.missed else "")]
        if not self.can_pace:
            whose = ("the controller's own steps are over budget" if c.over_budget >= c.slept
                     + c.woke_late else "the held ticks are the host's, not the controller's")
            out.append(f"WARNING: this host cannot pace {1 / self.dt:,.0f} Hz (wake-up lateness "
                       f"p99 {self.wake_p99 * ms:.3f} ms against a {self.dt * ms:.1f} ms tick, "
                       f"{self.share * 100:.2f} % held): {whose}; an isolated core and a "
                       "real-time priority help (docs/plant.md, 'Real time on a busy host')")
        return out


def longest_hold(deadline_missed: np.ndarray) -> int:
    """The most ticks in a row on a held torque (the longest run of ``deadline_missed``)."""
    missed = np.asarray(deadline_missed, dtype=bool)
    if not missed.any():
        return 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], missed.astype(np.int8), [0]))))
    return int((edges[1::2] - edges[::2]).max())


def realtime_report(pacing: Pacing, deadline_missed: np.ndarray, dt: float,
                    host: dict | None = None) -> RealtimeReport | None:
    """The report of a paced run from its pacing and ``deadline_missed`` (None: no
    :class:`MissCauses` on the pacing)."""
    causes = getattr(pacing, "misses", None)
    if not isinstance(causes, MissCauses):
        return None
    missed = np.asarray(deadline_missed, dtype=bool)
    late = np.asarray(getattr(pacing, "woke_late", []) or [0.0], dtype=float)
    longest = longest_hold(missed)
    host = host if isinstance(host, dict) else {}
    try:
        load = float(host.get("loadavg_1min"))
    except (TypeError, ValueError):
        load = float("nan")
    return RealtimeReport(ticks=len(missed), missed=int(missed.sum()), causes=causes,
                          wake_p50=float(np.percentile(late, 50)),
                          wake_p99=float(np.percentile(late, 99)), wake_max=float(late.max()),
                          longest_hold=longest, dt=float(dt), loadavg_1min=load,
                          cpus=_int(host.get("usable_cpus")))


def _int(v) -> int:
    try:
        return int(v)
    except (TypeError, ValueError):
        return 0


def default_pacing(realtime: bool, dt: float) -> Pacing | None:
    """The pacing of a run: wall clock if ``realtime``, else none (the unpaced simulation)."""
    return WallClock(dt) if realtime else None


__all__ = ["ticks_late", "Pacing", "WallClock", "InjectedTimes", "default_pacing", "MissCauses",
           "RealtimeReport", "realtime_report", "longest_hold"]
