"""The plant's compiled per-tick work (hqp_bench.kernels.plant_tick): the drives' checks and
write against a plain numpy statement of the rules written here (the same trip tick, kind,
joint, value and limit; the same applied torque, saturation flags and refusals), against the
drives' own numpy implementation (``Drives(compiled=False)``), and ``mj_step`` called at its
address against ``mujoco.mj_step``, to the bit."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hqp_bench.kernels import build as core
from hqp_bench.kernels.mujoco_c import handles
from hqp_bench.model.drives import Drives, DriveState
from hqp_bench.model.plant import MujocoPlant
from hqp_bench.model.robot import DEFAULT_MODEL, load_model
from hqp_bench.robots.limits import REFLEX_KINDS
from hqp_bench.robots.panda import PANDA_LIMITS

DT = 0.0005
JOINTS = [f"joint{i + 1}" for i in range(7)]


@pytest.fixture(scope="module")
def PK():
    return core.plant_kernel()


# ------------------------------------------------------------------ the rules, written out


def reference_run(limits, dt, commands):
    """The drives' rules, stated plainly: the first command enables (nothing to compare);
    then, in the order of ``limits.reflexes``, a check compares per joint |Δτ| (the command's
    change) with torque_rate·dt, |q̇| with velocity, |q̈| with acceleration and |Δq̈| (from the
    third command on) with jerk·dt; the first check with a joint over its bound trips, naming
    the joint of the largest quantity / bound, the value quantity·(1/dt) for the per-tick
    ones, the limit bound·(1/dt); from then on every command is refused. Returns the
    per-command answers and the trip ``(tick, kind, joint, value, limit)`` or None."""
    answers, trip = [], None
    prev = acc_prev = None
    taken = 0
    for tick, (tau, qd, qacc) in enumerate(commands):
        if trip is not None:
            answers.append(False)
            continue
        if prev is None:
            prev, acc_prev, taken = tau.copy(), qacc.copy(), 1
            answers.append(True)
            continue
        for kind in limits.reflexes:
            lim = np.array(getattr(limits, kind), dtype=float)
            per_tick = kind in ("torque_rate", "jerk")
            bound = lim * dt if per_tick else lim
            if kind == "torque_rate":
                x = np.abs(tau - prev)
            elif kind == "velocity":
                x = np.abs(qd)
            elif kind == "acceleration":
                x = np.abs(qacc)
            else:
                if taken < 2:
                    continue
                x = np.abs(qacc - acc_prev)
            if np.any(x > bound):
                j = int(np.argmax(x / bound))
                scale = 1.0 / dt if per_tick else 1.0
                trip = (tick, kind, JOINTS[j], float(x[j] * scale), float(bound[j] * scale))
                break
        if trip is not None:
            answers.append(False)
            continue
        prev, acc_prev, taken = tau.copy(), qacc.copy(), taken + 1
        answers.append(True)
    return answers, trip


def near_bound_commands(rng, limits, ticks):
    """Commands whose checked quantities sit near their bounds: each tick a few joints take a
    factor of the bound of 0.5, just under 1, exactly 1, just over 1 or 1.5 (the torque
    changes and the acceleration changes as steps from the last values), signs random."""
    factors = np.array([0.5, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 1.5])
    weights = np.array([0.55, 0.15, 0.15, 0.1, 0.05])
    n = limits.n

    def near(bound):
        f = np.where(rng.random(n) < 0.4, rng.choice(factors, n, p=weights), 0.3)
        return bound * f * rng.choice([-1.0, 1.0], n)

    tr = np.array(limits.torque_rate) * DT
    vel, acc, jerk = (np.array(getattr(limits, k)) for k in ("velocity", "acceleration", "jerk"))
    tau = rng.normal(0.0, 5.0, n)
    qacc = near(acc)
    out = []
    for _ in range(ticks):
        out.append((tau.copy(), near(vel), qacc.copy()))
        tau = tau + near(tr)
        qacc = qacc + near(jerk * DT) if rng.random() < 0.5 else near(acc)
    return out


def drives_run(drives, commands):
    answers = [drives.command(i * DT, tau, qd, qacc) for i, (tau, qd, qacc) in
               enumerate(commands)]
    rx = drives.reflex
    trip = None if rx is None else (round(rx.t / DT), rx.kind, rx.joint, rx.value, rx.limit)
    return answers, trip


@pytest.mark.parametrize("reflexes", [("torque_rate",), ("velocity",), ("acceleration",),
                                      ("jerk",), REFLEX_KINDS, "shuffled"])
def test_compiled_checks_follow_the_rules_near_every_bound(PK, reflexes):
    rng = np.random.default_rng(35)
    trips = set()
    for case in range(120):
        order = tuple(rng.permutation(REFLEX_KINDS)) if reflexes == "shuffled" else reflexes
        limits = PANDA_LIMITS.with_changes(reflexes=order)
        commands = near_bound_commands(rng, limits, int(rng.integers(2, 40)))
        expected = reference_run(limits, DT, commands)
        compiled = Drives(limits, JOINTS, DT)
        assert compiled.kernel is not None
        got = drives_run(compiled, commands)
        assert got == expected, (case, order)
        assert drives_run(Drives(limits, JOINTS, DT, compiled=False), commands) == expected
        if expected[1] is not None:
            trips.add(expected[1][1])
            assert compiled.state is DriveState.FAULT
    # every kind checked here tripped somewhere, and some cases ran through
    assert trips == set(REFLEX_KINDS if isinstance(reflexes, str) else reflexes)


def test_ties_and_equal_ratios_name_the_first_joint(PK):
    limits = PANDA_LIMITS.with_changes(reflexes=("velocity",), velocity=2.0)
    for drives in (Drives(limits, JOINTS, DT), Drives(limits, JOINTS, DT, compiled=False)):
        z = np.zeros(7)
        assert drives.command(0.0, z, z, z)
        assert drives.command(DT, z, np.full(7, 2.0), z)  # at the bound: not over it
        qd = np.array([0, 3.0, 0, -3.0, 0, 3.0, 0])  # three joints at the same ratio
        assert not drives.command(2 * DT, z, qd, z)
        assert (drives.reflex.joint, drives.reflex.value, drives.reflex.limit) == (
            "joint2", 3.0, 2.0)


def test_a_fault_reset_starts_again_from_the_first_command(PK):
    d = Drives(PANDA_LIMITS, JOINTS, DT)
    z = np.zeros(7)
    d.command(0.0, z, z, z)
    big = np.full(7, 5.0)
    assert not d.command(DT, big, z, z) and d.state is DriveState.FAULT
    d.power_off(DT)
    d.machine.fault_reset()  # (outside the drives' own calls: the kernel follows)
    assert d.command(2 * DT, big, z, z) and d.enabled  # enables: nothing to compare with
    assert not d.command(3 * DT, z, z, z) and d.reflex.t == 3 * DT


def test_command_refuses_vectors_of_another_length(PK):
    d = Drives(PANDA_LIMITS, JOINTS, DT)
    with pytest.raises(ValueError, match="need 7 values each"):
        d.command(0.0, np.zeros(6), np.zeros(7), np.zeros(7))
    with pytest.raises(ValueError, match="need 7 values each"):
        d.command(0.0, np.zeros((7, 1)), np.zeros(7), np.zeros(7))
    assert d.state is DriveState.SWITCHED_ON
    assert d.command(0.0, [0] * 7, np.zeros(7, dtype=np.float32), np.zeros(7))  # converted


# ------------------------------------------------------------------ the plant's write


def _plants(**kw):
    """A plant on the compiled kernel and one on the numpy rules and the bindings."""
    fast = MujocoPlant(load_model(DEFAULT_MODEL), **kw)
    slow = MujocoPlant(load_model(DEFAULT_MODEL), **kw)
    slow.drives.kernel = slow._kernel = None
    assert fast.drives.kernel is not None and fast._hd is None  # (after a first step)
    return fast, slow


def test_write_clips_flags_and_refuses_as_the_rules_say(PK):
    rng = np.random.default_rng(7)
    # saturation first, then a torque-rate trip (no velocity reflex: the arm may flail)
    limits = PANDA_LIMITS.with_changes(torque_rate=1e9, reflexes=("torque_rate",))
    fast, slow = _plants(drives=limits)
    tmax = np.array(PANDA_LIMITS.torque)
    tau = np.zeros(7)
    for tick in range(60):
        over = rng.random(7) < 0.3
        tau = np.where(over, tmax * rng.choice([-1.0, 1.0], 7) * rng.uniform(1, 2, 7),
                       rng.uniform(-1, 1, 7) * tmax)
        if tick % 7 == 0:
            tau[rng.integers(7)] = tmax[0] if rng.random() < 0.5 else -tmax[6]  # at a bound
        if tick == 45:
            tau = tau + 1e6  # 2e9 Nm/s: the reflex
        expected_on = tick < 45
        applied = np.clip(tau, -tmax, tmax) if expected_on else np.zeros(7)
        saturated = (applied != tau) if expected_on else np.zeros(7, dtype=bool)
        for p in (fast, slow):
            p.write(tau)
            assert np.array_equal(p.applied, applied) and np.array_equal(p.saturated, saturated)
            assert np.array_equal(p.data.ctrl, applied)
            p.step()
        assert np.array_equal(fast.data.qpos, slow.data.qpos)
        assert np.array_equal(fast.data.qvel, slow.data.qvel)
    for p in (fast, slow):
        assert p.powered_off and p.drives.reflex.kind == "torque_rate"
    assert fast.drives.reflex == slow.drives.reflex
    assert [(e.t, e.kind, e.detail) for e in fast.events] == [
        (e.t, e.kind, e.detail) for e in slow.events]


@pytest.mark.parametrize("bad", [np.r_[np.zeros(6), np.nan], np.r_[np.zeros(6), -np.inf],
                                 np.zeros(6), np.zeros(8), np.zeros((7, 1)), np.float64(1.0),
                                 [0.0] * 6])
def test_bad_torque_is_a_value_error_naming_it_and_changes_nothing(PK, bad):
    p = MujocoPlant(load_model(DEFAULT_MODEL))
    p.write(np.ones(7))
    applied = p.applied.copy()
    with pytest.raises(ValueError, match="plant: torque must be 7 finite values"):
        p.write(bad)
    assert np.array_equal(p.applied, applied) and p.drives.enabled


def test_write_names_buffers_of_another_length(PK):
    d = Drives(PANDA_LIMITS, JOINTS, DT)
    z = np.zeros(7)
    with pytest.raises(ValueError, match=r"need 7 values each, got \(9,\)"):
        d.write(z, np.zeros(9), z, z.copy(), np.zeros(7, dtype=bool), z.copy(), lambda: 0.0)
    assert d.write(z, z, z, z.copy(), np.zeros(7, dtype=bool), z.copy(), lambda: 0.0)


def test_any_vector_layout_writes_the_same(PK):
    base = np.linspace(-100, 100, 14)
    ro = base[::2].copy()
    ro.flags.writeable = False
    for tau in (base[::2], ro, list(base[::2]), base[::2].astype(np.float32)):
        p = MujocoPlant(load_model(DEFAULT_MODEL))
        p.write(tau)
        assert np.array_equal(p.applied, np.clip(np.asarray(tau, float),
                                                  -p.tau_max, p.tau_max))


# ------------------------------------------------------------------ mj_step at its address


def test_mj_step_at_its_address_is_mujoco_s_to_the_bit(PK, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # (MuJoCo logs its warnings to MUJOCO_LOG.TXT here)
    m = load_model(DEFAULT_MODEL)
    a, b = mujoco.MjData(m), mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for d in (a, b):
        d.qpos[:] = m.key_qpos[0]
        d.qvel[:] = rng.normal(0, 0.5, m.nv) if d is a else a.qvel
    hd = handles(m, a)
    for tick in range(400):
        a.ctrl[:] = b.ctrl[:] = rng.uniform(-20, 20, m.nu)
        if tick == 300:  # not finite: no error, MuJoCo warns and resets the data in both
            a.qvel[2] = b.qvel[2] = np.nan
        PK.plant_step(core.mujoco_at, hd)
        mujoco.mj_step(m, b)
    bad = mujoco.mjtWarning.mjWARN_BADQVEL
    assert a.warning[bad].number == b.warning[bad].number == 1
    assert a.time == b.time
    for name in ("qpos", "qvel", "qacc", "qfrc_constraint", "xpos", "act"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_the_plant_steps_at_the_address_unless_the_arena_is_half_used(PK, monkeypatch):
    calls = []
    binding = mujoco.mj_step
    monkeypatch.setattr(mujoco, "mj_step", lambda m, d: (calls.append(1), binding(m, d)))
    fast, slow = _plants(friction=True, pushes=[(0.01, 0.02, "link5", (0.0, 40.0, 0.0))],
                         delay_ticks=2)
    rng = np.random.default_rng(5)
    for tick in range(120):
        tau = rng.uniform(-0.1, 0.1, 7) + 5.0 * (tick == 80)  # a torque-rate trip at tick 80
        for p in (fast, slow):
            p.write(tau)
            p.step()
        assert np.array_equal(fast.read().q, slow.read().q)
        assert np.array_equal(fast.true_state().qd, slow.true_state().qd)
        assert np.array_equal(fast.friction_force, slow.friction_force)
    assert fast.powered_off and slow.powered_off  # braked (the model copied) at tick 81
    # the slow plant's steps, and the fast one's first step of its model and of the braked copy
    assert len(calls) == 120 + 2 and fast._hd is not None
    fast._arena_half = -1  # as if more than half the arena had been used: the bindings
    fast.step()
    slow.step()
    assert len(calls) == 124
    assert np.array_equal(fast.data.qpos, slow.data.qpos)
