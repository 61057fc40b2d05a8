"""Torque continuity of continuous transitions while hard or avoidance rows are active (issue 36).

With the torque limits as hard rows, a "continuous" stack change could step the commanded torque
by ~47 Nm in one tick: ``hqp-bench run swap3 --set 'tasks.T3.trajectory.offset_deg=[20,-30]'``
jumped 46.9 Nm at t ≈ 12.6 s, inside swap3's second transition (6-16 s), before the fix
(5609acb: the reference cascades' torque limits widened by 1/(1-β)). Two kinds of test:

1. the fold campaign of issue 36 as a regression test (swap3 with T3 folding the elbow);
2. a property test over random stack changes (insert, remove, replace, swap, any reorder)
   started where torque-limit, joint-limit or obstacle rows are active or about to become so.

Every run is a closed loop of the simulated arm, ``state = plant.read(); out =
controller.step(state.t, state.q, state.qd); plant.write(out.tau); plant.step()``, and every
torque change is between the commanded ``out.tau`` of consecutive ticks. No wall-clock time is
asserted.
"""

from __future__ import annotations

import copy
import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, example, given, seed, settings
from hypothesis import strategies as st

from hqp_bench.control import stack_edits
from hqp_bench.control.output import ControlOutput
from hqp_bench.scenario.build import Built, build
from hqp_bench.scenario.loading import load_scenario, parse_scenario, resolve_scenario

pytestmark = pytest.mark.slow  # every test here runs seconds of closed loop

#: Nm: a commanded torque may exceed its limit by this much (rounding; the hard rows hold to
#: the solver's tolerance and the controller clips τ into ±τ_max)
LIMIT_TOL = 1e-9


@dataclass
class ClosedLoop:
    """Per-tick record of one closed-loop run (tick i: the command for the state at ``t[i]``)."""

    t: np.ndarray  # s
    tau: np.ndarray  # (ticks, joints), the commanded out.tau
    fallback: np.ndarray  # out.fallback
    ok: np.ndarray  # out.ok (the cascade solved)
    saturated: np.ndarray  # the plant clipped the command (applied torque != commanded)
    in_transition: np.ndarray  # out.in_transition
    avoidance_rows: np.ndarray  # number of avoidance rows in the tick's cascades
    tau_max: np.ndarray  # the controller's limits (robot.limits.tau_max) during the run

    @property
    def dtau(self) -> np.ndarray:
        """Largest |Δτ| over the joints into each tick from the one before (entry i: into
        tick i + 1)."""
        return np.abs(np.diff(self.tau, axis=0)).max(axis=1)


def _recorder(built: Built, ticks: int) -> ClosedLoop:
    n = built.robot.n
    return ClosedLoop(t=np.zeros(ticks), tau=np.zeros((ticks, n)), fallback=np.zeros(ticks, bool),
                      ok=np.zeros(ticks, bool), saturated=np.zeros(ticks, bool),
                      in_transition=np.zeros(ticks, bool), avoidance_rows=np.zeros(ticks, int),
                      tau_max=built.robot.limits.tau_max.copy())


def _record(rec: ClosedLoop, i: int, t: float, out: ControlOutput, saturated: bool) -> None:
    rec.t[i] = t
    rec.tau[i] = out.tau
    rec.fallback[i] = out.fallback
    rec.ok[i] = out.ok
    rec.saturated[i] = saturated
    rec.in_transition[i] = out.in_transition
    rec.avoidance_rows[i] = len(out.avoidance_rows)


def simulate(built: Built, duration: float) -> ClosedLoop:
    """``duration`` seconds of the built scenario's closed loop."""
    plant, controller = built.plant, built.controller
    ticks = int(round(duration / plant.dt))
    rec = _recorder(built, ticks)
    for i in range(ticks):
        state = plant.read()
        out = controller.step(state.t, state.q, state.qd)
        plant.write(out.tau)
        plant.step()
        _record(rec, i, state.t, out, bool(plant.saturated.any()))
    return rec


def assert_sound(run: ClosedLoop, what: str) -> None:
    """Every tick solved without the fallback, and every command within the controller's limits."""
    assert not run.fallback.any(), f"{what}: fallback at t = {run.t[run.fallback][:5]} s"
    assert run.ok.all(), f"{what}: unsolved ticks at t = {run.t[~run.ok][:5]} s"
    excess = float((np.abs(run.tau) - run.tau_max).max())
    assert excess <= LIMIT_TOL, f"{what}: |τ| exceeds τ_max by {excess:.3g} Nm"


# =============================================================================== 1. fold campaign

#: Nm per tick: issue 36's target for the continuous strategy (with the fix, 5609acb: 0.0037-0.0038
#: on every offset below)
FOLD_DTAU_BOUND = 0.1
#: the abrupt variant's largest per-tick step must be at least this multiple of the continuous
#: one (issue 36's target; [20,-30] with the fix: 46.5 / 0.0038 ≈ 12,000)
ABRUPT_RATIO = 100.0
#: T3's offsets (deg, joints 1 and 4): the folds of the campaign (swap3 ships [20,-30] since
#: 341bf10), then the unfold swap3 shipped before
FOLDS = ((20, -30), (15, -30), (-20, -30), (10, -20), (0, -30), (30, -40))
UNFOLD = (15, 20)
#: s: swap3 in full (its three transitions: 0-5, 6-16, 18-28 s)
SWAP3_DURATION = 30.0
#: s: swap3 up to one second after its second transition (6-16 s), which holds every fold's jump
#: on the code before the fix (t = 12.1-13.2 s: 46.9 Nm for [20,-30]); the third transition
#: (18-28 s) is covered by the runs in full
SHORT_DURATION = 17.0
#: the offsets run in full: issue 36's reproduction and the unfold
FULL_RUNS = {(20, -30), UNFOLD}


def _fold_duration(offset: tuple[int, int]) -> float:
    """s: how long swap3 runs with T3's ``offset``."""
    return SWAP3_DURATION if offset in FULL_RUNS else SHORT_DURATION


def _fold_override(offset: tuple[int, int]) -> str:
    return f"tasks.T3.trajectory.offset_deg=[{offset[0]},{offset[1]}]"


@lru_cache(maxsize=None)
def swap3_run(offset: tuple[int, int], abrupt: bool = False) -> ClosedLoop:
    """swap3 (torque limits on, continuous strategy unless ``abrupt``) with T3's ``offset``, in
    full or to :data:`SHORT_DURATION` (:data:`FULL_RUNS`)."""
    sc = load_scenario(resolve_scenario("swap3"), [_fold_override(offset)])
    assert sc.controller.torque_limits and sc.controller.strategy == "continuous"
    return simulate(build(sc, abrupt=abrupt), _fold_duration(offset))


@pytest.mark.parametrize("offset", FOLDS + (UNFOLD,), ids=lambda o: f"T3[{o[0]},{o[1]}]")
def test_swap3_fold_is_continuous(offset: tuple[int, int]) -> None:
    """Issue 36's campaign: the largest per-tick |Δτ| over the joints and the run stays within
    :data:`FOLD_DTAU_BOUND`; no fallback, every tick solved, |τ| ≤ τ_max."""
    run = swap3_run(offset)
    assert_sound(run, f"swap3 T3 {list(offset)}")
    k = int(run.dtau.argmax())
    worst, t_worst = float(run.dtau[k]), float(run.t[k + 1])
    print(f"\nswap3 T3 {list(offset)} to {_fold_duration(offset):g} s: max Δτ {worst:.4f} Nm "
          f"per tick at t = {t_worst:.4f} s")
    assert worst <= FOLD_DTAU_BOUND, (
        f"swap3 T3 {list(offset)}: Δτ {worst:.3f} Nm in one tick at t = {t_worst:.4f} s "
        f"(bound {FOLD_DTAU_BOUND} Nm)")


def test_abrupt_fold_is_a_hundred_times_rougher() -> None:
    """The abrupt variant of the [20,-30] fold (``build(scenario, abrupt=True)``) steps the torque
    at least :data:`ABRUPT_RATIO` times more in one tick than the continuous one."""
    offset = FOLDS[0]
    cont, abrupt = swap3_run(offset), swap3_run(offset, abrupt=True)
    assert_sound(abrupt, f"swap3 T3 {list(offset)} abrupt")
    c, a = float(cont.dtau.max()), float(abrupt.dtau.max())
    print(f"\nswap3 T3 {list(offset)}: max Δτ continuous {c:.4f}, abrupt {a:.3f} Nm "
          f"(ratio {a / c:.0f})")
    assert a >= ABRUPT_RATIO * c, f"abrupt {a:.3f} Nm < {ABRUPT_RATIO:g} × continuous {c:.4f} Nm"


# =============================================================================== 2. property test

#: Nm per tick: the Panda's torque-rate limit, 1,000 Nm/s at 2 kHz (../shared/NOTES.md §3). The
#: bound was set before the fix could be measured; with it (5609acb) the transitions of this
#: file's examples stay at or below 0.05 Nm wherever both baselines are smooth.
DTAU_BOUND = 0.5
#: a plain stack's own jump, met again by the transitioning controller on a nearby state (its
#: closed loop has drifted from the plain one's), may come out this much larger
JUMP_MARGIN = 1.25
#: s: the transitions' durations are drawn from [MIN_DURATION, MAX_DURATION] (ms steps)
MIN_DURATION, MAX_DURATION = 1.0, 1.5
#: s: a transition starts up to this long (drawn, ms steps) before or after the setup's trigger,
#: the first tick at which its rows are active with the plain start stack
MAX_LEAD = 0.25
#: s: no transition starts earlier (the avoidance rows' start-up ramp is 0.2 s)
MIN_START = 0.25
#: s: a start stack's trigger must come by then (else the setup is broken)
MAX_TRIGGER = 2.5
#: s: simulated after the transition's end (its restructuring tick and a few more)
TAIL = 0.01
#: s: the plain start stack's run, long enough for any drawn transition after any trigger
PLAIN_DURATION = MAX_TRIGGER + MAX_LEAD + MAX_DURATION + TAIL
#: Nm: a command within this of its limit counts as binding (the compiled core clips τ into
#: ±τ_max; the hard rows hold to ~1e-7 relative)
BIND_TOL = 1e-4
#: at least this share of a setup's examples must have its rows active during the transition
#: (a change may take the arm away from a limit before the rows come in)
MIN_ACTIVE_SHARE = 0.5
#: drawn examples per setup and kind of change with the compiled core (each a few thousand
#: ticks of two closed loops: the plain old stack's is shared), and per kind with the
#: reference core (about 1 ms a tick)
EXAMPLES_PER_KIND, REFERENCE_EXAMPLES_PER_KIND = 2, 1
#: the profiles a change is drawn with (hqp_bench.transition.profiles)
PROFILES = ("smoothstep", "tanh")
#: the edits of hqp_bench.control.stack_edits, and any reorder (insertions, removals at once)
EDIT_KINDS = ("insert", "remove", "replace", "swap", "reorder")


def _joints(name: str, joints: list[str], kp: float, **reference) -> dict:
    """A joint-space task spec (scenario YAML as data)."""
    return {"name": name, "type": "joints", "joints": joints, "kp": kp, **reference}


def _quintic(offset_deg: list[float], duration: float) -> dict:
    """A quintic trajectory from t = 0 (an inserted task starts with the part already run: a
    target step)."""
    return {"trajectory": {"type": "quintic", "offset_deg": offset_deg, "start": 0.0,
                           "duration": duration}}


#: s: the extra tasks' quintics
EXTRA_DURATION = 2.0
# Tasks a change may add: joints 1 and 4 by +12° / -15° (joint 1 past joint_limit's soft limit
# of +10°), the wrist by 10° / 15°.
FOLD = _joints("fold", ["joint1", "joint4"], 100, **_quintic([12, -15], EXTRA_DURATION))
WRIST = _joints("wrist", ["joint6", "joint7"], 100, **_quintic([10, 15], EXTRA_DURATION))
_READY_Q4_DEG = -135.0  # joint 4 in the "ready" keyframe (deg)
# A step target far from the start (joint 1 at 25°, joint 4 unfolded by 25°) with a high gain:
# on top of the stack it asks for more than the lowered torque limits give.
SNAP = _joints("snap", ["joint1", "joint4"], 400, target_deg=[25.0, _READY_Q4_DEG + 25.0])
# The torque-bound setup's end-effector move: 41 cm in 0.6 s from t = 0.2 s; with the limits at
# TORQUE_SCALE joint 2 saturates during the move.
REACH = {"name": "reach", "type": "frame", "site": "ee", "kp": 400,
         "trajectory": {"type": "quintic", "offset": [0.3, 0.2, -0.2], "start": 0.2,
                        "duration": 0.6}}
POSTURE = {"name": "posture", "type": "posture", "kp": 100}
#: the torque-bound setup's limits as a share of the Panda's (gravity at the start needs at most
#: 25 % of any joint's). Only the controller's are lowered: the plant saturates at its own, so
#: it never clips a command (asserted), and the applied torque is the commanded one.
TORQUE_SCALE = 0.65
#: s: T3's fold in swap3 ends (its quintic runs 0-2 s). Moving T3 above T2 from there leaves
#: the old stack's T2 asking for more than the torque limits give: the torque-limited reference
#: cascade behind issue 36's jump (docs/transitions.md)
FOLD_END = 2.0


@dataclass(frozen=True)
class Change:
    """One example: the start stack, the requested one, and when (after the trigger) and how."""

    stack: tuple[str, ...]
    kind: str  # one of EDIT_KINDS
    new: tuple[str, ...]
    lead: float  # s after the setup's trigger (negative: before its rows come in)
    duration: float  # s
    profile: str

    def __str__(self) -> str:
        return (f"{self.kind} {list(self.stack)} -> {list(self.new)} ({self.duration:g} s, "
                f"{self.profile}, {self.lead:+.3f} s from the trigger)")


@dataclass(frozen=True)
class Setup:
    """A family of start states: a shipped scenario (model, start, avoidance) with its tasks (or
    ``tasks``) and the ``extras`` a change may add, started with one of the ``starts`` stacks,
    no events, its ``overrides``, and the controller's torque limits scaled by ``torque_scale``.
    ``trigger``: what must be active, ``"avoidance"`` rows or a ``"torque"`` at its limit, or a
    time (s) for a state known to put the plain stacks' torque rows in play."""

    name: str
    scenario: str
    starts: tuple[tuple[str, ...], ...]
    extras: tuple[dict, ...]
    trigger: str | float
    tasks: tuple[dict, ...] | None = None
    overrides: tuple[str, ...] = ()
    torque_scale: float = 1.0
    explicit: tuple[Change, ...] = ()  # examples always run

    @property
    def pool(self) -> tuple[str, ...]:
        """Every task a stack may hold."""
        return tuple(t["name"] for t in self._tasks()) + tuple(t["name"] for t in self.extras)

    def _shipped(self) -> dict:
        return yaml.safe_load(resolve_scenario(self.scenario).read_text(encoding="utf-8"))

    def _tasks(self) -> list[dict]:
        return list(self.tasks) if self.tasks is not None else self._shipped()["tasks"]

    def build(self, stack: tuple[str, ...], overrides: tuple[str, ...] = ()) -> Built:
        """Plant and controller started with ``stack`` (no requests queued)."""
        data = self._shipped()
        data["name"] = f"{data['name']}_{self.name}"
        data["tasks"] = copy.deepcopy(self._tasks() + list(self.extras))
        data["stack"] = list(stack)
        data.pop("events", None)
        path = resolve_scenario(self.scenario)
        # the drives only saturate: the setups drive the arm hard, and the test compares the
        # controller's torque steps (with the Panda's reflexes on, the torque setup's plain
        # stacks trip them: its snap at the first tick, 1,991-6,225 Nm/s; [reach, posture] by
        # the velocity reflex at 0.384 s, joint 2; measured)
        sc = parse_scenario(yaml.safe_dump(data, sort_keys=False), str(path),
                            list(self.overrides + overrides) + ["drives.reflexes=false"],
                            base_dir=path.parent)
        built = build(sc)
        built.robot.limits.tau_max[:] *= self.torque_scale  # in place: the controller reads it
        assert np.all(built.robot.limits.tau_max <= built.plant.tau_max)
        return built

    def active(self, run: ClosedLoop) -> np.ndarray | None:
        """Per tick: the setup's rows are active in the run's commands (None: not observable)."""
        if self.trigger == "avoidance":
            return run.avoidance_rows > 0
        if self.trigger == "torque":
            return (np.abs(run.tau) >= run.tau_max - BIND_TOL).any(axis=1)
        return None


#: The family a wider sampling found after the widening (docs/transitions.md, "Damping near a
#: rank loss"): the new stack puts the 6-D reach into the 5-D null space of the 2-D wrist, whose
#: projected Jacobian nears a rank loss; its exact reference (weight s ≈ 0.07) grows tick by
#: tick until it binds its widened torque rows and flips (112 Nm in one tick before the damping).
RANK_LOSS = Change(("snap", "reach", "posture"), "replace", ("wrist", "reach", "posture"), -0.123,
                   1.138, "tanh")
#: The same rank loss in the blended cascade itself: inserting the wrist on top puts the reach
#: into its null space from the first transition tick; the blended wrist target, growing with s,
#: drives the exact reach level into it (41.8 Nm in one tick at s = 0.02 before the blended
#: cascade was damped, against 26.3 Nm for the insertion applied abruptly).
BLEND_RANK_LOSS = Change(("reach", "snap", "posture"), "insert",
                         ("wrist", "reach", "snap", "posture"), -0.146, 1.23, "smoothstep")

SETUPS = {
    # joint 1's soft-limit row (±10°, 5° buffer) comes in as the EE moves 20 cm in -y (fold:
    # earlier, pushing joint 1 there itself)
    "joint_limit": Setup("joint_limit", "joint_limit",
                         (("ee", "posture"), ("ee", "fold", "posture"), ("fold", "ee", "posture"),
                          ("ee", "wrist", "posture")), (FOLD, WRIST), "avoidance"),
    # link 3's rows come in as the elbow swings towards the ball
    "obstacle": Setup("obstacle", "obstacle",
                      (("ee", "posture"), ("ee", "fold", "posture"), ("fold", "ee", "posture")),
                      (FOLD, WRIST), "avoidance"),
    # the ready pose, a fast EE move and lowered torque limits; explicit: the projected rank
    # losses a reference cascade and the blended cascade meet without damping
    "torque": Setup("torque", "swap3",
                    (("reach", "posture"), ("reach", "snap", "posture"),
                     ("snap", "reach", "posture")),
                    (SNAP, WRIST), "torque", tasks=(REACH, POSTURE), torque_scale=TORQUE_SCALE,
                    explicit=(RANK_LOSS, BLEND_RANK_LOSS)),
    # issue 36's fold (T3 [20,-30]) after swap3's first change, T3 moved to the top in 1-1.5 s
    # instead of 10 s (before the fix: 14-28 Nm in one tick)
    "fold": Setup("fold", "swap3", (("T2", "T3", "T1"),), (WRIST,), FOLD_END,
                  overrides=("tasks.T3.trajectory.offset_deg=[20,-30]",),
                  explicit=(Change(("T2", "T3", "T1"), "reorder", ("T3", "T2", "T1"), MAX_LEAD,
                                   MAX_DURATION, "smoothstep"),)),
}


@lru_cache(maxsize=None)
def plain_run(setup_name: str, stack: tuple[str, ...], overrides: tuple[str, ...]) -> ClosedLoop:
    """The setup with the plain ``stack`` (no transition) for PLAIN_DURATION: the trigger's run
    and every example's old-stack baseline (the same closed loop up to the change)."""
    return simulate(SETUPS[setup_name].build(stack, overrides), PLAIN_DURATION)


def trigger_time(setup: Setup, stack: tuple[str, ...], overrides: tuple[str, ...]) -> float:
    """The setup's trigger (s) with the plain ``stack``: its fixed time, or the first tick with
    its rows active."""
    if not isinstance(setup.trigger, str):
        return float(setup.trigger)
    run = plain_run(setup.name, stack, overrides)
    active = setup.active(run)
    assert active[run.t <= MAX_TRIGGER].any(), (
        f"{setup.name} {list(stack)}: no rows active within {MAX_TRIGGER} s")
    return float(run.t[int(active.argmax())])


@st.composite
def changes(draw: st.DrawFn, setup: Setup, kind: str) -> Change:
    """A start stack of the setup and one change of it of ``kind`` (every kind applies to every
    start: two tasks or more, one task outside)."""
    stack = list(draw(st.sampled_from(setup.starts)))
    outside = [name for name in setup.pool if name not in stack]
    if kind == "insert":
        new = stack_edits.insert(stack, draw(st.sampled_from(outside)),
                                 draw(st.integers(0, len(stack))))
    elif kind == "remove":
        new = stack_edits.remove(stack, draw(st.sampled_from(stack)))
    elif kind == "replace":
        new = stack_edits.replace(stack, draw(st.sampled_from(stack)),
                                  draw(st.sampled_from(outside)))
    elif kind == "swap":
        a, b = draw(st.lists(st.sampled_from(stack), min_size=2, max_size=2, unique=True))
        new = stack_edits.swap(stack, a, b)
    else:
        order = draw(st.permutations(setup.pool))
        new = list(order[:draw(st.integers(1, len(order)))])
        if new == stack:
            new = new[::-1]
    ms = 1e3  # draws in whole milliseconds
    lead = draw(st.integers(-round(MAX_LEAD * ms), round(MAX_LEAD * ms))) / ms
    duration = draw(st.integers(round(MIN_DURATION * ms), round(MAX_DURATION * ms))) / ms
    return Change(tuple(stack), kind, tuple(new), lead, duration, draw(st.sampled_from(PROFILES)))


@dataclass
class Outcome:
    """One example's largest per-tick |Δτ| over the transition's window, for the continuous
    transition and the two baselines."""

    dtau: float
    t_max: float  # s: the tick of ``dtau``
    plain_old: float
    plain_new: float
    active: bool | None  # the setup's rows were active during the window (None: not observable)
    ticks_damped: int = 0  # the continuous run's reference_use: ticks with damped references
    max_withheld: float = 0.0  # ... and the largest share of a step withheld

    @property
    def allowance(self) -> float:
        return max(DTAU_BOUND, JUMP_MARGIN * self.plain_old, JUMP_MARGIN * self.plain_new)


def run_change(setup: Setup, change: Change, overrides: tuple[str, ...] = ()) -> Outcome:
    """The change, continuous, and its two baselines from the same start, each in its own closed
    loop: the plain old stack (no request) and the new stack switched in abruptly."""
    t_start = max(MIN_START, round(trigger_time(setup, change.stack, overrides) + change.lead, 3))
    duration = t_start + change.duration + TAIL
    assert duration <= PLAIN_DURATION  # the old-stack baseline covers the whole run
    cont, abrupt = setup.build(change.stack, overrides), setup.build(change.stack, overrides)
    cont.controller.request(list(change.new), t_start, change.duration, profile=change.profile,
                            strategy="continuous")
    abrupt.controller.request(list(change.new), t_start, change.duration, strategy="abrupt")
    runs = {"continuous": simulate(cont, duration),
            "plain old stack": plain_run(setup.name, change.stack, overrides),
            "plain new stack (abrupt)": simulate(abrupt, duration)}
    for what, run in runs.items():
        assert_sound(run, f"{setup.name}: {change}: {what}")
        assert not run.saturated.any(), f"{setup.name}: {change}: {what}: the plant clipped τ"
    c, old, new = runs.values()
    during = np.flatnonzero(c.in_transition)
    assert during.size, f"{setup.name}: {change}: the transition did not run"
    # W: ticks first..last, the transition's and the restructuring tick after them
    first, last = int(during[0]), min(int(during[-1]) + 1, len(c.t) - 1)
    for run in (old, new):  # the same closed loop up to the change
        assert np.array_equal(run.tau[:first], c.tau[:first])
    window = slice(first - 1, last)  # dtau entries: the changes into ticks first..last
    k = int(c.dtau[window].argmax())
    active = setup.active(c)
    return Outcome(dtau=float(c.dtau[window][k]), t_max=float(c.t[first + k]),
                   plain_old=float(old.dtau[window].max()),
                   plain_new=float(new.dtau[first:last].max()),  # without its switch into `first`
                   active=None if active is None else bool(active[first:last + 1].any()),
                   ticks_damped=cont.controller.reference_use.ticks_damped,
                   max_withheld=cont.controller.reference_use.max_withheld)


def check_changes(setup: Setup, kinds: tuple[str, ...], examples_per_kind: int,
                  overrides: tuple[str, ...] = ()) -> None:
    """The property on ``examples_per_kind`` drawn changes of each of ``kinds`` and the setup's
    explicit ones, then the share of them with the rows active. Hypothesis draws with a fixed
    seed per setup and kind (deterministic, and not the same draws for every kind)."""
    seen: list[Outcome] = []

    def check(change: Change) -> None:
        out = run_change(setup, change, overrides)
        seen.append(out)
        print(f"{setup.name}: {change}: max Δτ {out.dtau:.4f} Nm at t = {out.t_max:.4f} s; plain "
              f"old {out.plain_old:.4f}, new {out.plain_new:.4f}; rows active: {out.active}")
        assert out.dtau <= out.allowance, (
            f"{setup.name}: {change}: Δτ {out.dtau:.3f} Nm in one tick at t = {out.t_max:.4f} s "
            f"> max({DTAU_BOUND}, {JUMP_MARGIN} × plain old stack {out.plain_old:.3f}, "
            f"{JUMP_MARGIN} × plain new stack {out.plain_new:.3f}) Nm")

    for kind in kinds:
        test = given(change=changes(setup, kind))(check)
        for change in setup.explicit:
            if change.kind == kind:
                test = example(change=change)(test)
        test = seed(zlib.crc32(f"{setup.name}/{kind}".encode()))(test)
        settings(max_examples=examples_per_kind, deadline=None, database=None,
                 phases=(Phase.explicit, Phase.generate),  # no shrinking: every example is a run
                 suppress_health_check=[HealthCheck.too_slow])(test)()
    observed = [o.active for o in seen if o.active is not None]
    if observed:
        share = sum(observed) / len(observed)
        assert share >= MIN_ACTIVE_SHARE, (
            f"{setup.name}: rows active during only {share:.0%} of the transitions")


@pytest.mark.parametrize("setup_name", list(SETUPS))
def test_transitions_add_no_torque_jumps(setup_name: str) -> None:
    """Property over random stack changes from states where the setup's rows are active or about
    to become active, with the compiled core.

    A change (insert, remove, replace, swap or any reorder of the start stack, duration ≥ 1 s)
    is requested at ``t_start`` = the setup's trigger ± MAX_LEAD: the first tick with its
    torque-limit, joint-limit or obstacle rows active in the plain start stack's closed loop (the
    fold setup: T3's fold end). Let Δτ(k) = max_i |τ_i(k) - τ_i(k-1)| be the per-tick change of
    the commanded torque and W the transition's ticks plus the restructuring tick after them.
    Two baselines start from the same state (the same closed loop up to ``t_start``, asserted)
    and run W in their own closed loops: the plain old stack (no request) and the plain new
    stack (the same request, abrupt: switched in on W's first tick, whose switch step is left
    out). Then:

    * every tick of all three runs: no fallback, the cascade solved, |τ_i| ≤ τ_max_i + LIMIT_TOL
      (the controller's limits), the plant applied the command unclipped;
    * max over W of Δτ ≤ max(DTAU_BOUND, JUMP_MARGIN · D_old, JUMP_MARGIN · D_new), with
      D_old, D_new the baselines' largest Δτ over W.

    The baselines are there because a strict HQP whose torque rows bind can itself be
    discontinuous (a higher level's optimal set may jump with the active set): the transition
    must not add jumps that neither plain stack has from that state, and otherwise stays under
    the Panda's torque-rate limit. (Plain stacks evaluated on the transition's own states are no
    fair baseline: the old stack, off its own path, can jump 174 Nm there in the swap3 fold.)
    In at least MIN_ACTIVE_SHARE of the examples the rows are active during W (where observable).
    """
    check_changes(SETUPS[setup_name], EDIT_KINDS, EXAMPLES_PER_KIND)


@pytest.mark.parametrize("change", [RANK_LOSS, BLEND_RANK_LOSS], ids=["reference", "blended"])
def test_exact_cascades_jump_at_the_projected_rank_loss(change: Change) -> None:
    """The test can fail, and the damping is what passes it: :data:`RANK_LOSS` (in a reference
    cascade) and :data:`BLEND_RANK_LOSS` (in the blended one) with exact cascades
    (``controller.transition_damping.lambda_max=0``) step the torque by more than the
    property's allowance, and by at most that with the default damping, which the controller
    reports (``reference_use``: ticks damped, share of a step withheld)."""
    setup = SETUPS["torque"]
    exact = run_change(setup, change, ("controller.transition_damping.lambda_max=0",))
    damped = run_change(setup, change)
    print(f"\n{change}: exact cascades {exact.dtau:.2f} Nm, damped {damped.dtau:.3f} Nm in "
          f"one tick (allowance {damped.allowance:.2f} Nm)")
    assert exact.dtau > exact.allowance
    assert damped.dtau <= damped.allowance
    assert exact.ticks_damped == 0 and damped.ticks_damped > 0
    assert 0.0 < damped.max_withheld <= 1.0


def test_transitions_add_no_torque_jumps_reference_core() -> None:
    """The same property with the numpy reference cascade (``controller.core=reference``) on
    issue 36's fold: its explicit example and drawn reorders and swaps."""
    check_changes(SETUPS["fold"], ("reorder", "swap"), REFERENCE_EXAMPLES_PER_KIND,
                  overrides=("controller.core=reference",))
