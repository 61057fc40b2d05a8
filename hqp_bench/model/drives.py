"""The joint drives behind the plant: limits, a CiA 402-like state machine and safety reflexes.

A real torque-controlled arm does not only saturate torque: its drives stop the robot when a
command breaks a limit (libfranka: ``controller_torque_discontinuity`` above 1,000 Nm/s, joint
velocity violations; ``../shared/NOTES.md`` §7). :class:`Drives` does the same for the
simulated arm, per tick, on the command the controller wrote:

* the torque is clipped at ``±torque`` (the saturation the plant always did);
* a **reflex** trips when a checked limit is broken: the torque rate ``|τ_k - τ_{k-1}| / dt`` of
  the command (from the second command on: the drives are enabled by the first one), the
  measured joint velocity, and, when asked for, the joint acceleration and jerk of the last
  tick;
* on a reflex the drives go from ``operation_enabled`` to ``fault``: the command is refused
  (no motor torque from that tick on) and the event is recorded (:class:`Reflex`, event kind
  ``reflex``); the fault reaction closes the brakes and switches the power stage off
  (``powered_off``, event kind ``powered_off``). The plant then brakes the arm
  (:meth:`~hqp_bench.model.plant.MujocoPlant.step`).

Nothing here knows MuJoCo: the plant hands in the command, the velocity and the acceleration.
A tick's write (:meth:`Drives.write`: the finiteness, the saturation and the checks) is one
call of the compiled plant kernel (:mod:`hqp_bench.kernels.plant_tick`); the state machine,
the events and the reflex's report stay here. Without the compiled core (it cannot load, or
``Drives(..., compiled=False)``) the same rules run in numpy (:meth:`Drives._command_numpy`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Iterable, Sequence

import numpy as np

from hqp_bench.arrays import all_finite, clip_into
from hqp_bench.kernels.build import CoreUnavailable, plant_kernel
from hqp_bench.kernels.codes import (DRIVE_APPLIED, DRIVE_BAD_INPUT, DRIVE_ENABLED,
                                     DRIVE_ENABLING, DRIVE_F_ACC_PREV, DRIVE_F_BOUND,
                                     DRIVE_F_DIFF, DRIVE_F_HI, DRIVE_F_LO, DRIVE_F_PREV,
                                     DRIVE_I_CHECKS, DRIVE_I_JOINT, DRIVE_I_KIND, DRIVE_I_STATE,
                                     DRIVE_I_TICKS, DRIVE_KIND_ACCELERATION, DRIVE_KIND_JERK,
                                     DRIVE_KIND_TORQUE_RATE, DRIVE_KIND_VELOCITY, DRIVE_REFUSED,
                                     DRIVE_REFUSING, DRIVE_TRIP, DRIVE_WAITING)
from hqp_bench.robots.limits import REFLEX_KINDS, REFLEX_UNITS, DriveLimits, Limits  # noqa: F401
from hqp_bench.signals.events import Event

EVENT_REFLEX = "reflex"  # the event of a tripped reflex (Event.kind)
EVENT_POWERED_OFF = "powered_off"  # the event of the drives' power stage switching off


class DriveState(str, Enum):
    """CiA 402 states the simulated drives pass through (a subset: no quick stop)."""

    SWITCHED_ON = "switched_on"  # powered, waiting for the first valid command
    OPERATION_ENABLED = "operation_enabled"  # applying the commanded torque
    FAULT = "fault"  # a reflex tripped: the command is refused, the fault reaction runs
    POWERED_OFF = "powered_off"  # power stage off, brakes closed (until a fault reset)


#: the allowed transitions, by the method that makes them
TRANSITIONS: dict[str, tuple[tuple[DriveState, ...], DriveState]] = {
    "enable": ((DriveState.SWITCHED_ON,), DriveState.OPERATION_ENABLED),
    "trip": ((DriveState.OPERATION_ENABLED,), DriveState.FAULT),
    "power_off": ((DriveState.FAULT,), DriveState.POWERED_OFF),
    "fault_reset": ((DriveState.POWERED_OFF,), DriveState.SWITCHED_ON),
}


class DriveStateError(RuntimeError):
    """A transition the state machine does not allow from its current state."""


class DriveStateMachine:
    """The drives' state (:class:`DriveState`) and its transitions (:data:`TRANSITIONS`)."""

    def __init__(self) -> None:
        self.state = DriveState.SWITCHED_ON

    def _go(self, action: str) -> None:
        sources, target = TRANSITIONS[action]
        if self.state not in sources:
            raise DriveStateError(f"drives: cannot {action.replace('_', ' ')} in state "
                                  f"{self.state.value} (only from "
                                  f"{', '.join(s.value for s in sources)})")
        self.state = target

    def enable(self) -> None:
        self._go("enable")

    def trip(self) -> None:
        self._go("trip")

    def power_off(self) -> None:
        self._go("power_off")

    def fault_reset(self) -> None:
        self._go("fault_reset")


@dataclass(frozen=True)
class Reflex:
    """A tripped reflex: at time ``t`` (s) joint ``joint``'s ``kind`` (one of
    :data:`REFLEX_KINDS`) reached ``value`` (absolute, in its unit) over ``limit``."""

    t: float
    kind: str
    joint: str
    value: float
    limit: float

    @property
    def unit(self) -> str:
        return REFLEX_UNITS[self.kind]

    def detail(self) -> str:
        """The event's detail: ``torque_rate joint4: value 71954 Nm/s > limit 1000 Nm/s``
        (read back by :meth:`from_event`)."""
        return (f"{self.kind} {self.joint}: value {self.value!r} {self.unit} > limit "
                f"{self.limit!r} {self.unit}")  # (repr: the numbers read back exactly)

    def event(self) -> Event:
        return Event(self.t, EVENT_REFLEX, self.detail())

    @classmethod
    def from_event(cls, ev: Any) -> "Reflex":
        """The reflex an event of kind ``reflex`` records (ValueError for another text)."""
        m = _DETAIL.fullmatch(str(ev.detail))
        if ev.kind != EVENT_REFLEX or m is None or m["kind"] not in REFLEX_UNITS:
            raise ValueError(f"not a reflex event: {ev.kind}: {ev.detail!r}")
        return cls(float(ev.t), m["kind"], m["joint"], float(m["value"]), float(m["limit"]))

    def as_dict(self) -> dict:
        return {"kind": self.kind, "joint": self.joint, "value": self.value,
                "limit": self.limit, "unit": self.unit, "t": self.t}


_DETAIL = re.compile(r"(?P<kind>\w+) (?P<joint>\S+): value (?P<value>\S+) \S+ > limit "
                     r"(?P<limit>\S+) \S+")


def first_reflex(events: Iterable[Any]) -> Reflex | None:
    """The first reflex recorded in ``events`` (a trace's or a recording's), or None."""
    for ev in events:
        if ev.kind == EVENT_REFLEX:
            return Reflex.from_event(ev)
    return None


def powered_off_at(events: Iterable[Any]) -> float | None:
    """When the drives switched off (s), from a run's events; None if they never did."""
    return next((float(ev.t) for ev in events if ev.kind == EVENT_POWERED_OFF), None)


#: the compiled checks' code of each reflex kind
_KIND_CODES = {"torque_rate": DRIVE_KIND_TORQUE_RATE, "velocity": DRIVE_KIND_VELOCITY,
               "acceleration": DRIVE_KIND_ACCELERATION, "jerk": DRIVE_KIND_JERK}


@dataclass
class Drives:
    """The drives of ``limits.n`` joints with joint names ``joints``, at tick ``dt`` (s).
    ``compiled``: check through the compiled plant kernel when the compiled core loads (else,
    and with False, the numpy implementation of the same rules)."""

    limits: DriveLimits
    joints: Sequence[str]
    dt: float
    machine: DriveStateMachine = field(default_factory=DriveStateMachine)
    events: list[Event] = field(default_factory=list)
    reflex: Reflex | None = None
    powered_off_at: float | None = None
    compiled: bool = True

    def __post_init__(self) -> None:
        lim = self.limits
        n = lim.n
        # the per-tick bounds of the checked quantities: (kind, bound, scale to its unit)
        self._checks = []
        for kind in lim.reflexes:
            bound = np.asarray(getattr(lim, kind), dtype=float)
            if kind in ("torque_rate", "jerk"):  # compared per tick: |Δ| <= limit dt
                self._checks.append((kind, bound * self.dt, 1.0 / self.dt))
            else:
                self._checks.append((kind, bound, 1.0))
        self.brake_torque = np.asarray(lim.brake_torque or lim.torque, dtype=float)
        # the tables both implementations keep their numbers in (hqp_bench.kernels.plant_tick)
        self._fw = fw = np.zeros((DRIVE_F_BOUND + len(self._checks), n))
        fw[DRIVE_F_HI] = np.asarray(lim.torque, dtype=float)
        fw[DRIVE_F_LO] = -fw[DRIVE_F_HI]
        self._iw = iw = np.zeros(DRIVE_I_KIND + len(self._checks), dtype=np.int64)
        iw[DRIVE_I_CHECKS] = len(self._checks)
        for k, (kind, bound, _) in enumerate(self._checks):
            fw[DRIVE_F_BOUND + k] = bound
            iw[DRIVE_I_KIND + k] = _KIND_CODES[kind]
        self._prev = fw[DRIVE_F_PREV]  # the last command
        self._acc_prev = fw[DRIVE_F_ACC_PREV]
        self._diff = fw[DRIVE_F_DIFF]
        self._state_seen: DriveState | None = None  # the state iw[DRIVE_I_STATE] stands for
        self.kernel = None  # the compiled plant kernel, when in use
        if self.compiled:
            try:
                self.kernel = plant_kernel()
            except CoreUnavailable:
                pass

    @property
    def state(self) -> DriveState:
        return self.machine.state

    @property
    def enabled(self) -> bool:
        return self.machine.state is DriveState.OPERATION_ENABLED

    def _sync(self) -> None:
        """The kernel's state from the machine's (after a transition made outside a check)."""
        st = self.machine.state
        self._iw[DRIVE_I_STATE] = (DRIVE_WAITING if st is DriveState.SWITCHED_ON else
                                   DRIVE_ENABLED if st is DriveState.OPERATION_ENABLED else
                                   DRIVE_REFUSING)
        self._state_seen = st

    def command(self, t: float, tau: np.ndarray, qd: np.ndarray, qacc: np.ndarray) -> bool:
        """Take the command ``tau`` of the tick at time ``t`` with the measured velocity ``qd``
        and the acceleration ``qacc`` of the last tick; False when the drives do not apply it
        (a reflex tripped now or earlier, see the module)."""
        kernel = self.kernel
        if kernel is None:
            return self._command_numpy(t, tau, qd, qacc)
        if self.machine.state is not self._state_seen:
            self._sync()
        try:
            code = kernel.drive_checks(_vector(tau), _vector(qd), _vector(qacc), self._fw,
                                       self._iw)
        except TypeError:  # not vectors
            code = DRIVE_BAD_INPUT
        if code == DRIVE_APPLIED:
            return True
        if code == DRIVE_BAD_INPUT:
            raise ValueError(f"drives: the command, the velocity and the acceleration need "
                             f"{self.limits.n} values each, got {np.shape(tau)}, "
                             f"{np.shape(qd)}, {np.shape(qacc)}")
        return self._outcome(code, t)

    def write(self, tau: np.ndarray, qd: np.ndarray, qacc: np.ndarray, applied: np.ndarray,
              saturated: np.ndarray, ctrl: np.ndarray, clock) -> bool | None:
        """A tick's write: the command ``tau`` (float64) clipped at the torque limits into
        ``applied`` (``saturated``: the joints it clipped) and checked (:meth:`command`, with
        the velocity ``qd`` and acceleration ``qacc``); ``applied`` is 0 and ``saturated``
        False when the drives do not apply it; ``ctrl`` (the actuators' controls) gets
        ``applied``. ``clock()`` gives the tick's time, asked for only when a reflex trips.
        Returns whether the command is applied, or None (nothing changed) when ``tau`` is not
        n finite values. The vectors are the plant's own: C-contiguous, writable, n values."""
        kernel = self.kernel
        if kernel is None:
            return self._write_numpy(tau, qd, qacc, applied, saturated, ctrl, clock)
        if self.machine.state is not self._state_seen:
            self._sync()
        try:
            code = kernel.drive_write(tau, qd, qacc, self._fw, self._iw, applied, saturated, ctrl)
        except TypeError:  # not a C-contiguous, writable float64 vector: a contiguous copy
            tau = np.array(tau, dtype=float)
            if tau.ndim != 1:
                return None
            code = kernel.drive_write(tau, qd, qacc, self._fw, self._iw, applied, saturated, ctrl)
        if code == DRIVE_APPLIED:
            return True
        if code == DRIVE_BAD_INPUT:
            n = self.limits.n
            if qd.shape != (n,) or qacc.shape != (n,) or applied.shape != (n,) \
                    or saturated.shape != (n,) or ctrl.shape != (n,):
                raise ValueError(f"drives: the velocity, acceleration, applied torque, "
                                 f"saturation flags and controls need {n} values each, got "
                                 f"{qd.shape}, {qacc.shape}, {applied.shape}, "
                                 f"{saturated.shape}, {ctrl.shape}")
            return None
        return self._outcome(code, clock)

    def _outcome(self, code: int, t) -> bool:
        """The state machine and the events after the compiled checks answered ``code`` (not
        ``DRIVE_APPLIED``); ``t`` the time or a callable that gives it."""
        if code == DRIVE_ENABLING:
            self.machine.enable()
            self._state_seen = self.machine.state
            return True
        if code == DRIVE_REFUSED:
            return False
        kind, bound, scale = self._checks[code - DRIVE_TRIP]
        j = int(self._iw[DRIVE_I_JOINT])
        self._trip(t() if callable(t) else t, kind, j, float(self._diff[j] * scale),
                   float(bound[j] * scale))
        self._state_seen = self.machine.state
        return False

    # ------------------------------------------------ the same rules in numpy (no kernel)
    def _write_numpy(self, tau, qd, qacc, applied, saturated, ctrl, clock) -> bool | None:
        if tau.shape != (self.limits.n,) or not all_finite(tau):
            return None
        fw = self._fw
        clip_into(tau, fw[DRIVE_F_LO], fw[DRIVE_F_HI], out=applied)
        np.not_equal(applied, tau, out=saturated)
        ok = self._command_numpy(clock, tau, qd, qacc)
        if not ok:
            applied[:] = 0.0  # refused: no motor torque after a reflex
            saturated[:] = False
        ctrl[:] = applied
        return ok

    def _command_numpy(self, t, tau: np.ndarray, qd: np.ndarray, qacc: np.ndarray) -> bool:
        m = self.machine
        iw = self._iw
        if m.state is DriveState.SWITCHED_ON:
            m.enable()  # the first valid command enables the drives: no previous one to compare
            self._prev[:] = tau
            self._acc_prev[:] = qacc
            iw[DRIVE_I_TICKS] = 1
            return True
        if m.state is not DriveState.OPERATION_ENABLED:
            return False
        diff = self._diff
        for kind, bound, scale in self._checks:
            if kind == "torque_rate":
                np.subtract(tau, self._prev, out=diff)
            elif kind == "velocity":
                diff[:] = qd
            elif kind == "acceleration":
                diff[:] = qacc
            else:  # jerk: the change of the acceleration over the last tick
                np.subtract(qacc, self._acc_prev, out=diff)
                if iw[DRIVE_I_TICKS] < 2:  # no acceleration before the first step
                    continue
            np.abs(diff, out=diff)
            if (diff > bound).any():
                j = int(np.argmax(diff / bound))
                self._trip(t() if callable(t) else t, kind, j, float(diff[j] * scale),
                           float(bound[j] * scale))
                return False
        self._prev[:] = tau
        self._acc_prev[:] = qacc
        iw[DRIVE_I_TICKS] += 1
        return True

    def _trip(self, t: float, kind: str, joint: int, value: float, limit: float) -> None:
        self.machine.trip()
        self.reflex = Reflex(float(t), kind, str(self.joints[joint]), value, limit)
        self.events.append(self.reflex.event())

    def power_off(self, t: float) -> None:
        """The fault reaction's end: power stage off, brakes closed (the plant brakes)."""
        self.machine.power_off()
        self.powered_off_at = float(t)
        self.events.append(Event(float(t), EVENT_POWERED_OFF,
                                 f"brakes closed after the {self.reflex.kind} reflex"
                                 if self.reflex else "brakes closed"))


__all__ = ["DriveLimits", "DriveState", "DriveStateError", "DriveStateMachine", "Drives",
           "Reflex", "REFLEX_KINDS", "REFLEX_UNITS", "TRANSITIONS", "EVENT_REFLEX",
           "EVENT_POWERED_OFF", "first_reflex", "powered_off_at"]


def _vector(a) -> np.ndarray:
    """``a`` as the kernel takes it: a C-contiguous, writable float64 array (a copy if not)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous \
            and a.flags.writeable:
        return a
    return np.array(a, dtype=float)
