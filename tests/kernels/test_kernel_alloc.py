"""The compiled tick allocates nothing: numba's NRT allocation counters across kernel calls.

Every temporary of a kernel call lives in the :class:`~hqp_bench.kernels.workspace.Workspace`'s scratch
arenas, and the kernel is compiled without numba's runtime (``_nrt=False``), so a call does not
even wrap its array arguments in reference-counted records (an ordinary ``@njit`` function
makes one NRT allocation per array argument: the probe below shows the counters see that).
Each kernel call after a run's first must leave the counters where they were.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

from hqp_bench.kernels import build as core
from hqp_bench.kernels.codes import PRM_HEADER
from hqp_bench.kernels import workspace
from hqp_bench.kernels.workspace import Workspace
from hqp_bench.qp.damping import TransitionDamping
from hqp_bench.qp.hqp import HierarchicalQP, Level
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build
from hqp_bench.transition.program import AVOID_KEY, TickProgram
from hqp_bench.transition.specs import plain_spec


@njit
def _probe(*args):
    """An ordinary (runtime-managed) numba function taking what a kernel entry takes: the
    counters see its argument records, so they are on and would see a kernel allocation."""
    return 0


def _allocs() -> int:
    return rtsys.get_allocation_stats().alloc


@pytest.fixture
def nrt_stats():
    was = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    yield
    if not was:
        _nrt_python.memsys_disable_stats()


class _Recorder:
    """Wraps :meth:`TickProgram.run` (the controller's kernel call, with its arguments bound
    once: :meth:`TickProgram.bind`): per call, its NRT allocations, how many cascades it
    ran, how often the arenas grew."""

    def __init__(self, monkeypatch):
        self.calls: list[tuple[int, int, int, int]] = []  # (allocs, cascades run, growths, rows)
        run = TickProgram.run
        rec = self

        def measured(prog, kernel, ws, *dynamics):
            grown = ws.grown
            args = (prog.rows, prog.fb, prog.lv, prog.rmap, prog.refx, prog.xs, prog.meta,
                    prog.pref, prog.refmap, prog.roots, prog.prm, prog.out, *dynamics)
            _probe(*args, ws.scratch, ws.iscratch)  # compiled once per argument types
            a0 = _allocs()
            _probe(*args, ws.scratch, ws.iscratch)
            assert _allocs() - a0 >= len(args), "the NRT counters are off"
            a0 = _allocs()
            status = run(prog, kernel, ws, *dynamics)
            extra = _allocs() - a0
            rec.calls.append((extra, prog.out[4], ws.grown - grown, prog.rows.shape[0]))
            return status

        monkeypatch.setattr(TickProgram, "run", measured)


def _run_scenario(name, seconds, overrides=()):
    sc = load_scenario(scenarios_dir() / f"{name}.yaml", list(overrides))
    b = build(sc)
    plant, ctl = b.plant, b.controller
    avoid_ticks = 0
    for _ in range(int(round(seconds / plant.dt))):
        st = plant.read()
        out = ctl.step(st.t, st.q, st.qd)
        assert out.ok, out.message
        for prog in ctl.programs.programs.values():
            hit = prog.blocks.get(AVOID_KEY)
            avoid_ticks += bool(hit and hit[1])
        plant.write(out.tau)
        plant.step()
    return ctl, avoid_ticks


@pytest.mark.parametrize("name,seconds,overrides", [
    ("swap3", 0.6, ()),  # a transition: the blended cascade and its offset cascades per tick
    ("swap3", 0.4, ("controller.strategy=interpolate",)),  # two roots per tick
    ("obstacle", 1.5, ()),  # the avoidance rows (an inequality level) appear
])
def test_scenario_ticks_allocate_nothing_in_the_kernel(nrt_stats, monkeypatch, name, seconds,
                                                        overrides):
    core.load()
    rec = _Recorder(monkeypatch)
    ctl, avoid_ticks = _run_scenario(name, seconds, overrides)
    calls = rec.calls[1:]  # the first call of the run may still compile or size the arenas
    assert len(calls) > 100
    bad = [i for i, c in enumerate(calls) if c[0] != 0]
    assert not bad, f"{len(bad)} kernel calls allocated (first: call {bad[0]}: {calls[bad[0]][0]})"
    assert max(c[1] for c in calls) > 1, "no tick ran several cascades"
    if name == "obstacle":
        assert avoid_ticks > 0, "no tick had avoidance rows"


def _three_level_program(order=("E", "D", "I")):
    """The levels ``order`` of: E an equality level, D a duplicate of its first row
    (rank-deficient: the SVD path), I an inequality level violated at E's optimum (the
    active-set step must move it), F another equality level; under hard bounds, 7 variables.
    E, D, I reach the level QP and the minimum-norm factors; E, I, F the null-space update
    after an active-set level. Returns the program and its levels."""
    n = 7
    rng = np.random.default_rng(5)
    A0 = rng.normal(size=(3, n))
    b0 = rng.normal(size=3)
    A1 = np.vstack([A0[:1], A0[:1]])  # rank 1 after level 0: fully dependent
    b1 = np.array([b0[0], b0[0]])
    A2 = rng.normal(size=(4, n))
    x_eq = np.linalg.lstsq(A0, b0, rcond=None)[0]
    lo2 = A2 @ x_eq + 1.0  # violated by the equality optimum by 1 in every row
    hi2 = lo2 + 0.5
    A3, b3 = rng.normal(size=(3, n)), rng.normal(size=3)
    levels = {"E": Level(A0, b0, b0), "D": Level(A1, b1, b1), "I": Level(A2, lo2, hi2),
              "F": Level(A3, b3, b3)}
    hard = Level(np.eye(n), -100 * np.ones(n), 100 * np.ones(n))

    blocks = {("task", k): levels[k].m for k in order}
    prog = TickProgram([plain_spec(list(order))], blocks, {}, n, hard.m, "avoid", 0, 0)
    for kind, key, A, lo, hi in prog.views:
        A[:], lo[:], hi[:] = levels[key].A, levels[key].lower, levels[key].upper
    A, lo, hi = prog.hard
    A[:], lo[:], hi[:] = hard.A, hard.lower, hard.upper
    # the tolerances and the default damping of the reference cascades
    HierarchicalQP(n, core="reference").kernel_header(TransitionDamping(), prog.prm[:PRM_HEADER])
    return prog, levels


def test_an_active_set_level_allocates_nothing(nrt_stats, monkeypatch):
    """The program of :func:`_three_level_program` (every kind of level), with arenas far too
    small at first: they grow, the answer is the same, nothing allocated."""
    n = 7
    big, levels = _three_level_program()
    A0, b0 = levels["E"].A, levels["E"].lower
    A2, lo2, hi2 = levels["I"].A, levels["I"].lower, levels["I"].upper
    K = core.load()
    assert big.run(K, Workspace(n)) == 0
    x = big.x()
    assert np.all(A2 @ x >= lo2 - 1e-7) and np.all(A2 @ x <= hi2 + 1e-7)  # level I satisfied
    assert np.allclose(A0 @ x, b0, atol=1e-9)  # without giving up level E
    small, _ = _three_level_program()
    ws = Workspace(n)
    ws.ensure(small.n_cascades, small.max_levels, small.max_rows)
    ws.scratch, ws.iscratch = np.zeros(8), np.zeros(4, dtype=np.int64)  # far too small
    rec = _Recorder(monkeypatch)
    for _ in range(3):
        assert small.run(K, ws) == 0
        np.testing.assert_array_equal(small.x(), x)  # the same to the bit
    assert ws.grown > 0 and rec.calls[0][2] > 0  # the arenas grew on the first call only
    assert [c[2] for c in rec.calls[1:]] == [0, 0]
    assert [c[0] for c in rec.calls[1:]] == [0, 0]


def _one_call(monkeypatch, order):
    """The program of ``order`` (:func:`_three_level_program`) and the arguments of its kernel
    call, the arenas and the address table left out."""
    prog, _ = _three_level_program(order)
    _, args = prog.bind(core.load(), Workspace(prog.n))
    return prog, args[:-3]


@pytest.mark.parametrize("order", [("E", "D", "I"), ("E", "I", "F")])
def test_a_call_cut_short_anywhere_by_its_arenas_can_be_repeated(monkeypatch, order):
    """Every float-arena size short of a call's need, and every int-arena size: the kernel
    raises ArenaFull wherever the carve fails, in ``run_program`` or in a helper it calls by
    address (whose exception crosses that call as numba's own would), and the same call with
    room gives the same answer to the bit."""
    K = core.load()
    prog, args = _one_call(monkeypatch, order)

    def attempt(floats: int, ints: int):
        """The call with arenas of these sizes: its solution, or None after ArenaFull."""
        prog.xs[:] = np.nan  # a call that wrote nothing must not pass for the same answer
        prog.out[:] = -1
        try:
            K.run_program(*args, np.zeros(floats), np.zeros(ints, dtype=np.int64),
                          workspace.helper_at)
        except workspace.ArenaFull:
            return None
        assert prog.out[0] == 0
        return prog.x().copy()

    x = attempt(1 << 16, 1 << 12)
    for kind in ("floats", "ints"):
        short = 0
        for size in range(1 << 16):
            got = attempt(size, 1 << 12) if kind == "floats" else attempt(1 << 16, size)
            if got is None:
                short += 1
                continue
            np.testing.assert_array_equal(got, x)
            if all(g is not None for g in (attempt(size + d, 1 << 12) if kind == "floats"
                                           else attempt(1 << 16, size + d) for d in (1, 7, 100))):
                break
        assert short > 10, f"the {kind} arena was never too small"


def test_an_error_in_each_helper_called_by_address_reaches_the_caller(monkeypatch):
    """Each helper ``run_program`` calls by address, replaced in the address table by a
    function of its declared signature that raises: the call raises that error, as it
    would from a linked helper. An unfilled table (address 0) raises instead of jumping."""
    K = core.load()
    programs = [_one_call(monkeypatch, order) for order in (("E", "D", "I"), ("E", "I", "F"))]

    def raised(table):
        """What each program's call raised with this address table (None: nothing)."""
        got = []
        for _, args in programs:
            try:
                K.run_program(*args, np.zeros(1 << 16), np.zeros(1 << 12, dtype=np.int64), table)
                got.append(None)
            except (ValueError, RuntimeError) as exc:
                got.append(str(exc))
        return got

    assert raised(workspace.helper_at) == [None, None]
    for slot, name in enumerate(K.CALLED_AT):
        params = ", ".join(f"a{i}" for i in range(len(K.SIGNATURES[name])))
        scope = {}
        exec(f"def stub({params}):\n    raise ValueError('stub of {name}')", scope)
        stub = njit(_nrt=False)(scope["stub"])
        stub.compile(K.CALLED_AT[name](*K.SIGNATURES[name]))
        cres = stub.overloads[K.SIGNATURES[name]]
        table = workspace.helper_at.copy()
        table[slot] = cres.library.get_pointer_to_function(cres.fndesc.mangled_name)
        assert f"stub of {name}" in raised(table), name
    assert all("no address" in r for r in raised(np.zeros_like(workspace.helper_at)))
