"""Deadlines as the drives see them (realtime runs), tested with injected step times: the
hold-previous-torque rule exactly, against a hand-written schedule; never a wall-clock time."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.scenario.build import build
from hqp_bench.cli.app import main
from hqp_bench.runs.realtime import InjectedTimes, WallClock, ticks_late
from hqp_bench.io.record import load
from hqp_bench.runs.runner import run_scenario
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import load_scenario, resolve_scenario

ROOT = Path(__file__).resolve().parents[2]
DT = 0.5e-3
TICKS = 40


@pytest.mark.parametrize("duration, late", [
    (0.0, 0), (0.2e-3, 0), (0.5e-3, 0), (0.500001e-3, 1), (0.7e-3, 1), (1.0e-3, 1),
    (1.0001e-3, 2), (1.3e-3, 2), (1.5e-3, 2), (1.51e-3, 3), (5.0e-3, 9)])
def test_ticks_late(duration, late):
    assert ticks_late(duration, DT) == late


def _injected_run(times: dict[int, float], wake: dict[int, int] | None = None, ticks=TICKS):
    pacing = InjectedTimes(lambda k: times.get(k, 0.1e-3), wake=wake)
    res = run_scenario("swap3", record=False, duration=ticks * DT, pacing=pacing)
    return res.trace, pacing


def _reference(schedule: dict[int, str | int], ticks=TICKS):
    """The same scenario stepped by hand: ``schedule[k]`` is "own" (the step of tick k drives
    it), "hold" (the drives keep the previous torque; a step may still be released at k if
    k is in ``released``) or the tick whose step's torque drives tick k."""
    built = build(load_scenario(resolve_scenario("swap3")))
    plant, ctrl = built.plant, built.controller
    torques, applied, q = {}, [], []
    held = np.zeros(plant.n)
    for k in range(ticks):
        state = plant.read()
        q.append(state.q.copy())
        what = schedule.get(k, "own")
        if what == "own" or k in schedule.get("released", ()):
            torques[k] = ctrl.step(state.t, state.q, state.qd).tau.copy()
        if what == "own":
            cmd = torques[k]
        elif what == "hold":
            cmd = held
        else:
            cmd = torques[what]
        plant.write(cmd)
        plant.step()
        applied.append(np.array(cmd))
        held = np.array(cmd)
    return np.array(applied), np.array(q)


def test_on_time_steps_give_the_unpaced_trace_exactly():
    paced, _ = _injected_run({})
    plain = run_scenario("swap3", record=False, duration=TICKS * DT).trace
    assert not paced.deadline_missed.any() and not plain.deadline_missed.any()
    for key in ("q", "qd", "tau", "tau_applied", "beta", "ee_pos"):
        np.testing.assert_array_equal(getattr(paced, key), getattr(plain, key), err_msg=key)


def test_late_steps_hold_the_previous_torque_exactly():
    # tick 10: 1.3 ms -> ticks 10, 11 hold, its torque drives 12, next step at 13;
    # tick 20: 0.7 ms -> tick 20 holds, its torque drives 21, next step at 22;
    # tick 30: exactly 1.0 ms -> on time for tick 31's deadline: 30 holds, 31 gets it.
    tr, pacing = _injected_run({10: 1.3e-3, 20: 0.7e-3, 30: 1.0e-3})
    assert np.flatnonzero(tr.deadline_missed).tolist() == [10, 11, 20, 30]
    no_step = [11, 12, 21, 31]
    assert [k for k in range(TICKS) if k not in pacing.released] == no_step
    assert np.flatnonzero(~np.isfinite(tr.solve_time)).tolist() == no_step
    assert (tr.n_qp[no_step] == 0).all() and (tr.n_qp[[10, 13, 20, 22]] > 0).all()
    assert np.isnan(tr.beta[no_step]).all() and np.isnan(tr.ee_pos[no_step]).all()

    tau_ref, q_ref = _reference({10: "hold", 11: "hold", 12: 10, 20: "hold", 21: 20,
                                 30: "hold", 31: 30, "released": (10, 20, 30)})
    np.testing.assert_array_equal(tr.tau, tau_ref)
    np.testing.assert_array_equal(tr.q, q_ref)  # so step 13 read the state after the holds
    np.testing.assert_array_equal(tr.tau[10], tr.tau[9])
    np.testing.assert_array_equal(tr.tau[11], tr.tau[9])
    assert not np.array_equal(tr.tau[12], tr.tau[9])


def test_a_late_first_step_leaves_the_drives_on_zero_torque():
    tr, _ = _injected_run({0: 0.8e-3})
    assert np.flatnonzero(tr.deadline_missed).tolist() == [0]
    assert (tr.tau[0] == 0).all() and np.isfinite(tr.solve_time[0])
    tau_ref, _ = _reference({0: "hold", 1: 0, "released": (0,)})
    np.testing.assert_array_equal(tr.tau, tau_ref)


def test_a_controller_that_wakes_up_late_skips_to_the_current_tick():
    tr, pacing = _injected_run({}, wake={5: 8})
    assert np.flatnonzero(tr.deadline_missed).tolist() == [5, 6, 7]
    assert 5 not in pacing.released and 8 in pacing.released
    tau_ref, q_ref = _reference({5: "hold", 6: "hold", 7: "hold"})
    np.testing.assert_array_equal(tr.tau, tau_ref)
    np.testing.assert_array_equal(tr.q, q_ref)


class _FakeClock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        self.t += 1e-7  # each reading takes 0.1 µs, so spinning ends
        return self.t


def test_wall_clock_release_times_with_a_fake_clock():
    clock = _FakeClock(100.0)
    w = WallClock(DT, spin=1.0, clock=clock)  # spin through every wait: no real sleep
    assert w.release(0) == 0
    assert w.step_time(0, 3e-3) == 0.0  # the first step is on time: the bus starts now
    r1 = w.t0 + DT
    assert abs(r1 - clock.t) < 1e-6
    assert w.release(1) == 1 and clock.t >= r1
    assert w.step_time(1, 0.2e-3) == pytest.approx(0.2e-3, abs=1e-6)
    clock.t = w.t0 + 5.3 * DT  # descheduled: woke up during tick 5
    assert w.release(2) == 5
    assert w.wake_late == pytest.approx(0.3 * DT, abs=1e-6)
    assert w.step_time(5, 0.1e-3) == pytest.approx(0.3 * DT + 0.1e-3, abs=1e-6)


def test_deadline_missed_is_recorded_and_reported(tmp_path, capsys):
    res = run_scenario("swap3", out=tmp_path, duration=TICKS * DT,
                       pacing=InjectedTimes({10: 1.3e-3}, default=0.1e-3))
    tr = load(res.path)
    np.testing.assert_array_equal(tr.deadline_missed, res.trace.deadline_missed)
    np.testing.assert_array_equal(tr.tau, res.trace.tau)
    assert tr.meta["realtime"] is True and not res.trace.error
    assert res.metrics.deadline_miss_share == pytest.approx(2 / TICKS)
    assert main(["report", str(res.path), "--json"]) == 0
    import json

    rep = json.loads(capsys.readouterr().out)
    assert rep["swap3"]["deadline_miss_share"] == pytest.approx(2 / TICKS)
    assert main(["report", str(res.path)]) == 0
    out = capsys.readouterr().out
    assert "deadline missed" in out and "5.00 %" in out


def test_the_default_run_is_unpaced_and_misses_nothing(tmp_path):
    res = run_scenario("swap3", out=tmp_path, duration=TICKS * DT)
    assert not res.trace.deadline_missed.any() and res.trace.meta["realtime"] is False
    assert not load(res.path).deadline_missed.any()


def test_realtime_key_and_flag_are_validated(tmp_path, capsys):
    sc = load_scenario(resolve_scenario("swap3"), ["controller.realtime=true"])
    assert sc.controller.realtime is True
    assert load_scenario(resolve_scenario("swap3")).controller.realtime is False
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "scenarios" / "swap3.yaml").read_text()
    assert "controller:" in text
    bad.write_text(text.replace("controller:", "controller:\n  realtime: 3", 1))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(bad)
    msg = str(exc.value)
    assert "bad.yaml:" in msg and "realtime" in msg and "\n" not in msg.strip()
    assert main(["validate", str(bad)]) == 2
    assert main(["run", "swap3", "--set", "controller.realtime=3", "--out", str(tmp_path)]) == 2
    assert "controller.realtime" in capsys.readouterr().err
    proc = subprocess.run([sys.executable, "-m", "hqp_bench.cli", "run", "swap3",
                           "--realtime=yes"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "--realtime" in proc.stderr


def test_the_summary_names_the_causes_of_the_misses_and_the_longest_hold():
    """Issue 32: every held tick has one cause, counted by the loop: a step over its tick
    (controller over budget), a tick slept through (the controller woke up after it began),
    a late wake-up that left a step too little of its tick. Injected: a 1.3 ms step at tick
    10 (2 held ticks), a wake-up at tick 25 for the step due at 20 (5 slept through), a step
    of 0.4 ms released 0.2 ms late at tick 32 (0.6 ms: 1 held tick)."""
    from hqp_bench.runs.realtime import RealtimeReport, realtime_report
    from hqp_bench.runs.runner import summary_line

    class LateWake(InjectedTimes):
        def step_time(self, tick, solve_time):
            self.wake_late = 0.2e-3 if tick == 32 else 0.0
            return self.wake_late + (0.4e-3 if tick == 32 else super().step_time(tick, 0.0))

    pacing = LateWake({10: 1.3e-3}, default=0.1e-3, wake={20: 25})
    res = run_scenario("swap3", record=False, duration=TICKS * DT, pacing=pacing)
    rt = res.realtime
    assert isinstance(rt, RealtimeReport)
    missed = res.trace.deadline_missed
    assert (rt.causes.over_budget, rt.causes.slept, rt.causes.woke_late) == (2, 5, 1)
    assert rt.missed == rt.causes.total == int(missed.sum()) == 8
    assert rt.longest_hold == 5 and not rt.can_pace  # 20 % of the ticks held
    assert res.metrics.longest_hold_ticks == 5  # (report --json: from the recording's ticks)
    text = summary_line(res)
    assert "deadline missed on 20.00 % of ticks (8 of 40); longest hold 5 ticks (2.5 ms)" in text
    assert "woke up after the tick began 5 ticks, late wake-up 1, controller over budget 2" in text
    assert "mostly: the controller woke up after its tick had begun" in text
    assert "WARNING: this host cannot pace 2,000 Hz" in text
    assert "isolated core" in text
    # a host that paces: no warning, the same counts from the same rule
    quiet = realtime_report(InjectedTimes({}, default=0.1e-3), np.zeros(4000, bool), DT)
    assert quiet.can_pace and quiet.missed == 0 and not any("WARNING" in x for x in quiet.lines())
