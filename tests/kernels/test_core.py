"""The compiled core (``core="compiled"``, numba) against the numpy reference core and the
independent reference solver: the same answers to 1e-9 on random hierarchies (equality,
mixed, degenerate and rank-deficient cases, hard rows), the same cascades of a transition, and
clear failures when the kernel is unavailable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.qp.hqp import HierarchicalQP, HQPStatus, Level
from hqp_bench.transition.plans import TransitionPlan
from hqp_bench.transition.program_solver import ProgramSolver
from hqp_bench.transition.solver import CascadeSolver
from hqp_bench.transition.specs import blended_spec, plain_spec

EQ_TOL = 1e-9


def levels_of(triplets):
    return [Level(A=A, lower=lo, upper=hi, name=f"L{k}") for k, (A, lo, hi) in enumerate(triplets)]


def hard_of(triplet):
    return None if triplet is None else Level(*triplet, name="hard")


def both(problem):
    comp = HierarchicalQP(problem.n, core="compiled")
    ref = HierarchicalQP(problem.n, core="reference")
    lv, hard = levels_of(problem.levels), hard_of(problem.hard)
    return comp.solve(lv, hard), ref.solve(lv, hard), comp


def scale(v) -> float:
    return max(1.0, float(np.max(np.abs(np.asarray(v)), initial=0.0)))


def mismatch(problem, sc, sr, tol=EQ_TOL) -> str | None:
    if sc.status != sr.status:
        return f"seed {problem.seed}: status {sc.status!r} vs reference {sr.status!r}"
    if not sr.ok:
        return None
    dx = float(np.max(np.abs(sc.x - sr.x)))
    if dx > tol * scale(sr.x):
        return f"seed {problem.seed}: |x_compiled - x_reference| = {dx:.3e}"
    for k, (a, b) in enumerate(zip(sc.slacks, sr.slacks)):
        d = float(np.max(np.abs(a - b), initial=0.0))
        if d > tol * scale(problem.levels[k][0] @ sr.x):
            return f"seed {problem.seed}: level {k} slack differs by {d:.3e}"
    if sc.freedom != sr.freedom:
        return f"seed {problem.seed}: freedom {sc.freedom} vs {sr.freedom}"
    return None


def check_all(problems, conditioned=False):
    """Compiled vs reference core on every problem: 1e-9 (relative to the solution's size);
    with ``conditioned``, on the cases the independent reference diagnoses as ill-conditioned
    (grey slacks, condition numbers up to ~1e8) 1e-9 times the condition number, since two
    correct factorisations then differ by rounding amplified that much."""
    bad, settled = [], 0
    for p in problems:
        sc, sr, comp = both(p)
        settled += comp.n_reference == 0
        tol = EQ_TOL
        if conditioned:
            diag = R.reference_solution(p).diag
            if not diag["well_conditioned"]:
                tol = EQ_TOL * max(1.0, float(diag.get("cond", 1.0)))
        msg = mismatch(p, sc, sr, tol)
        if msg:
            bad.append(msg + "\n" + p.describe())
    assert not bad, f"{len(bad)} of {len(problems)} differ; first:\n" + "\n\n".join(bad[:2])
    return settled


def test_mixed_hierarchies_match_the_reference_core():
    """300 random mixed hierarchies (the property suite's, with hard rows, degenerate and
    rank-deficient levels): the kernel settles nearly all and agrees to 1e-9."""
    problems = [R.random_mixed_problem(np.random.default_rng(s), seed=s)
                for s in range(10_000, 10_300)]
    settled = check_all(problems, conditioned=True)
    assert settled >= 0.9 * len(problems), f"the kernel settled only {settled} of 300"


def test_equality_stacks_match_the_reference_core_and_the_nullspace_recursion():
    for consistent in (True, False):
        problems = []
        for seed in range(200):
            rng = np.random.default_rng(seed)
            Js, xds, n = R.random_equality_stack(rng, consistent=consistent)
            p = R.Problem(n, [(J, d.copy(), d.copy()) for J, d in zip(Js, xds)], None,
                          {"equality"}, seed)
            problems.append(p)
            sc = HierarchicalQP(n).solve(levels_of(p.levels))
            x_ns = R.nullspace_recursion(Js, xds)
            assert np.max(np.abs(sc.x - x_ns)) <= 1e-6 * scale(x_ns), seed
        assert check_all(problems) == len(problems)  # closed form: never handed over


def test_compiled_answers_match_the_independent_reference_solver():
    bad = []
    for s in range(20_000, 20_080):
        p = R.random_mixed_problem(np.random.default_rng(s), seed=s)
        ref = R.reference_solution(p)
        if not ref.well_conditioned:
            continue
        sol = HierarchicalQP(p.n).solve(levels_of(p.levels), hard_of(p.hard))
        if not sol.ok or np.max(np.abs(sol.x - ref.x)) > 1e-6 * scale(ref.x):
            bad.append(s)
    assert not bad, f"seeds differing from the reference solver: {bad}"


@pytest.mark.parametrize("n", [3, 12, 56])
def test_any_number_of_variables(n):
    """Nothing assumes 7 variables (the scaling benchmark goes to 56)."""
    rng = np.random.default_rng(n)
    lv = [Level(rng.normal(size=(n // 3 + 1, n)), *(2 * [rng.normal(size=n // 3 + 1)])),
          Level(rng.normal(size=(n // 2, n)), -np.ones(n // 2), np.ones(n // 2)),
          Level(np.eye(n), np.zeros(n), np.zeros(n))]
    hard = Level(np.eye(n), -5 * np.ones(n), 5 * np.ones(n))
    sc = HierarchicalQP(n).solve(lv, hard)
    sr = HierarchicalQP(n, core="reference").solve(lv, hard)
    assert sc.ok and sr.ok
    np.testing.assert_allclose(sc.x, sr.x, atol=EQ_TOL * scale(sr.x))


def test_rank_deficient_and_duplicated_rows():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 7))
    A = np.vstack([J, J[:2], 2 * J[1:2] - J[0:1]])  # duplicated and dependent rows
    b = A @ rng.normal(size=7)
    lv = [Level(A, b, b), Level(rng.normal(size=(2, 7)), -np.ones(2), np.ones(2)),
          Level(np.eye(7), np.zeros(7), np.zeros(7))]
    sc = HierarchicalQP(7).solve(lv)
    sr = HierarchicalQP(7, core="reference").solve(lv)
    assert sc.ok and sc.freedom == sr.freedom and sr.freedom[:2] == [7, 4]  # rank 3 of 6 rows
    np.testing.assert_allclose(sc.x, sr.x, atol=EQ_TOL)


def test_infeasible_hard_rows_are_never_solved():
    for s in range(20):
        rng = np.random.default_rng(s)
        hard = R.random_infeasible_hard(rng, 7)
        sol = HierarchicalQP(7).solve([Level(np.eye(7), np.zeros(7), np.zeros(7))],
                                      hard_of(hard))
        assert sol.status != HQPStatus.SOLVED


def _task(rng, m, kind):
    A = rng.normal(size=(m, 7))
    b = rng.normal(0, 5.0, m)
    if kind == "eq":
        return Level(A, b, b)
    return Level(A, b - rng.uniform(0, 2, m), b + rng.uniform(0, 2, m))


@pytest.mark.parametrize("old,new", [
    (["T0", "T1", "T2"], ["T1", "T0", "T2"]),
    (["T2", "T1", "T0"], ["T0", "T2", "T1"]),
    (["T0", "T1", "T2"], ["X", "T0", "T1", "T2"]),
    (["X", "T0", "T1", "T2"], ["T0", "T1", "T2"]),
    (["T0", "T1", "T2"], ["T0", "X", "T2"]),
])
def test_transition_cascades_match_the_reference_core(old, new):
    """The several cascades of a transition tick (blended, old, new; shared prefixes), solved
    by the compiled core's tick program: the same answer, level solves, freedom and slacks as
    the reference core's CascadeSolver."""
    rng = np.random.default_rng(5)
    levels = {"T0": _task(rng, 4, "eq"), "T1": _task(rng, 3, "eq"), "T2": _task(rng, 3, "ineq"),
              "X": _task(rng, 3, "ineq")}
    hard = Level(np.diag(rng.uniform(0.5, 2, 7)), -20 * np.ones(7), 20 * np.ones(7))
    plan = TransitionPlan.build(old, new)
    comp = ProgramSolver(HierarchicalQP(7), hard, levels.__getitem__)
    ref = HierarchicalQP(7, core="reference")
    settled = 0
    for s in np.linspace(0, 1, 41):
        tick = comp.solve(lambda b: [blended_spec(plan, b)], float(s))
        settled += tick.by_program  # (else a level went to the QP backend: the reference's)
        sc, qc = tick.states[0], tick.n_qp
        cs = CascadeSolver(ref, hard, lambda e: levels[e.task])
        sr, qr = cs.solve(blended_spec(plan, float(s)), "blend"), cs.n_qp
        assert sc.ok and sr.ok
        np.testing.assert_allclose(sc.x, sr.x, atol=EQ_TOL * scale(sr.x), err_msg=f"s={s}")
        assert qc == qr, f"s={s}: {qc} level solves vs reference {qr}"
        assert sc.freedom == sr.freedom
        for a, b in zip(sc.slacks, sr.slacks):
            np.testing.assert_allclose(a, b, atol=1e-9 * scale(b))
    assert settled >= 30  # the compiled core answered most ticks (measured: 35 to 41 of 41)


def test_wrong_shapes_and_nan_give_the_reference_errors():
    hqp = HierarchicalQP(3)
    with pytest.raises(ValueError, match="A has 4 columns, solver expects 3"):
        hqp.solve([Level(np.ones((2, 4)), np.zeros(2), np.zeros(2), "bad")])
    with pytest.raises(ValueError, match="not finite"):
        hqp.solve([Level(np.array([[np.nan, 1.0, 0.0]]), np.zeros(1), np.zeros(1))])


def test_unknown_core_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown HQP core 'fast'.*compiled.*reference"):
        HierarchicalQP(3, core="fast")


def test_a_kernel_that_cannot_load_says_why_and_the_reference_still_runs():
    """numba made unimportable in a fresh interpreter: the compiled core fails in one line
    naming the cause, core='reference' solves."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "from hqp_bench.qp.hqp import HierarchicalQP, Level\n"
        "from hqp_bench.kernels.build import CoreUnavailable\n"
        "try:\n"
        "    HierarchicalQP(2)\n"
        "except CoreUnavailable as e:\n"
        "    print('ERR', e)\n"
        "s = HierarchicalQP(2, core='reference').solve([Level(np.eye(2), np.ones(2), np.ones(2))])\n"
        "print('REF', s.ok, s.x.tolist())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    lines = out.stdout.splitlines()
    assert out.returncode == 0, out.stderr
    err = [ln for ln in lines if ln.startswith("ERR")]
    assert len(err) == 1 and "numba" in err[0] and "core='reference'" in err[0], lines
    assert "\n" not in err[0]
    assert lines[-1] == "REF True [1.0, 1.0]"


def test_an_unwritable_package_directory_sends_numba_s_cache_elsewhere(tmp_path, monkeypatch):
    from hqp_bench.kernels import build as core

    name = f"hqp-bench-{core.build_key()}"
    blocker = tmp_path / "site-packages-file"
    blocker.write_text("")  # a file where the package directory would be: nothing can be written
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert core.cache_dir(blocker) == tmp_path / "cache" / "hqp-bench" / "numba" / name
    # a writable package directory: its own __pycache__
    assert core.cache_dir(tmp_path) == tmp_path / "__pycache__" / name
    # a NUMBA_CACHE_DIR of the user's: under it; one that is the folder already: itself
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert core.cache_dir(tmp_path) == tmp_path / "mine" / name
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine" / name))
    assert core.cache_dir(tmp_path) == tmp_path / "mine" / name


def test_one_build_key_over_every_kernel_file_and_the_build_options(tmp_path, monkeypatch):
    """The kernels' cache folder is named by a hash over the build options and every file of
    hqp_bench/kernels: an edit of any of them (a shared code, a time law, a helper) or another
    option is another folder, so numba never serves code built from other sources (it keys a
    function on its own file only)."""
    import shutil

    from hqp_bench.kernels import build as core

    copy = tmp_path / "kernels"
    shutil.copytree(core.KERNELS_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    key = core.build_key(copy)
    assert key == core.build_key()
    files = sorted(p.name for p in copy.glob("*.py"))
    assert {"build.py", "cascade.py", "codes.py", "rows.py", "time_laws.py",
            "workspace.py"} <= set(files)
    for name in files:
        path = copy / name
        text = path.read_bytes()
        path.write_bytes(text + b"\n")
        assert core.build_key(copy) != key, name
        path.write_bytes(text)
    assert core.build_key(copy) == key
    monkeypatch.setitem(core.BUILD_ENV, "NUMBA_LOOP_VECTORIZE", "1")
    assert core.build_key(copy) != key
    monkeypatch.undo()
    monkeypatch.setattr(core, "INTERNAL_OPT", 2)
    assert core.build_key(copy) != key


def test_every_compiled_function_is_a_kernel_file_s_and_cached_under_the_key():
    """What numba compiles into the kernels is defined in hqp_bench/kernels (so under the
    build key) and cached in the key's folder; a kernel module imported past load() is
    refused rather than cached under numba's own key."""
    from hqp_bench.kernels import build as core

    K, RK = core.load(), core.rows_kernel()
    folder = core.cache_dir()
    seen = 0
    for module in (K, RK):
        for f in vars(module).values():
            if hasattr(f, "stats") and getattr(f, "py_func", None) is not None:
                assert f.py_func.__module__.startswith("hqp_bench.kernels."), f.py_func
                assert Path(f.stats.cache_path).is_relative_to(folder), f.stats.cache_path
                seen += 1
    assert seen > 40
    code = "import hqp_bench.kernels.rows"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode != 0 and "imported through hqp_bench.kernels.build.load()" in res.stderr


LOAD_AND_COUNT = """
from hqp_bench.kernels import build as core
core.load()
K, RK = core._kernel, core._rows
fs = [getattr(K, f) for f in core.HELPER_BUILDS] + [getattr(RK, f) for f in core.ROWS_IN_HELPER]
print(core.compiled_now, len(fs), sum(sum(f.stats.cache_misses.values()) for f in fs))
"""


def test_the_helper_process_of_a_first_build_fills_the_cache(tmp_path, monkeypatch):
    """A first build on two CPUs: everything the child process builds meanwhile is loaded
    from the cache by the parent, which compiles none of it. With one CPU there is no child.
    A load that finds part of the kernel cached builds the rest and reports a build
    (``compiled_now``), also when only a helper's entry is missing (a build interrupted
    half-way), and a load of a complete cache reports none. A build says so on stderr before
    it starts ("compiling ...") and after it ("compiled ... in N s"); a cache load says
    neither."""
    from hqp_bench.machine import usable_cpus
    from hqp_bench.kernels import build as core

    monkeypatch.setattr(core, "usable_cpus", lambda: 1)
    assert core._start_helper_build() is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    root = Path(core.__file__).resolve().parents[2]

    def load() -> tuple[bool, int, int, bool]:
        """A new process's load: compiled_now, the functions only the helper builds, how
        many of them this process compiled, whether it said it compiles before it did (and
        that it compiled, after)."""
        res = subprocess.run([sys.executable, "-c", LOAD_AND_COUNT], cwd=root,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        now, count, misses = res.stdout.split()[-3:]
        before = res.stderr.find("hqp-bench: compiling the HQP core")
        after = res.stderr.find("hqp-bench: compiled the HQP core in")
        assert (before >= 0) == (after >= 0), res.stderr  # both lines or neither
        return now == "True", int(count), int(misses), 0 <= before < after

    now, count, misses, said = load()
    assert now and said and count == len(core.HELPER_BUILDS) + len(core.ROWS_IN_HELPER)
    if usable_cpus() >= 2:
        assert misses == 0, "the parent compiled what the helper process was to build"
    lost = sorted((tmp_path / "cache").rglob("*._level_qp-*"))
    assert lost
    for f in lost:
        f.unlink()
    assert load() == (True, count, 1, True)  # the level QP alone is rebuilt, and said
    assert load() == (False, count, 0, False)


def _probe_pair():
    """Two fresh numba functions of this module, not cached: ``_internal_probe(x) = x + 1``
    (named as a kernel-internal function) and ``entry_probe(x)``, which calls it."""
    from numba import njit

    @njit(cache=False)
    def _internal_probe(x):
        return x + 1

    @njit(cache=False)
    def entry_probe(x):
        return _internal_probe(x) * 2

    return _internal_probe, entry_probe


def test_a_declared_helper_compiled_out_of_order_is_refused():
    """A declared helper that a caller built before it had compiled for the caller's argument
    types ends with two specialisations: the load refuses that instead of linking either."""
    from types import SimpleNamespace

    from numba import float64, int64, njit

    from hqp_bench.kernels import build as core

    callee, caller = _probe_pair()
    K = SimpleNamespace(SIGNATURES={"_internal_probe": (float64,), "entry_probe": (int64,)},
                        CALLED_AT={}, _internal_probe=callee, entry_probe=caller)
    core._compile_declared(K, ["entry_probe"])  # compiles _internal_probe(int64) on the way
    with pytest.raises(RuntimeError, match="_internal_probe was compiled for 2 signatures"):
        core._compile_declared(K, ["_internal_probe"])
    fresh = SimpleNamespace(SIGNATURES=K.SIGNATURES, CALLED_AT={},
                            _internal_probe=njit(cache=False)(callee.py_func))
    core._compile_declared(fresh, ["_internal_probe"])  # in order: one specialisation, no more
    assert len(fresh._internal_probe.overloads) == 1
    with pytest.raises(TypeError):
        fresh._internal_probe(np.zeros(2))  # would need another specialisation


def test_bench_compares_the_cores_side_by_side_and_reports_compile_s():
    import json
    import math

    from hqp_bench.io.jsonout import dumps
    from hqp_bench.runs.bench import _variants, bench, table

    assert [v[2] for v in _variants(("proxsuite", "quadprog"), ("compiled", "reference"))] == [
        "", "@reference", "@quadprog", "@quadprog+reference"]
    res = bench(["swap3"], duration=0.05, cores=("compiled", "reference"))
    runs = res["runs"]
    assert set(runs) == {"reach", "reach@reference", "swap3", "swap3-abrupt", "swap3@reference",
                         "swap3-abrupt@reference"}
    for key, r in runs.items():
        assert r["tick_mean_s"] > 0 and r["tick_p99_s"] >= r["tick_p50_s"] and r["rtf"] > 0
        assert r["core"] == ("reference" if "@reference" in key else "compiled")
        assert len(r["host_probe_us"]) == 2 and all(0 < x < 1e5 for x in r["host_probe_us"])
    assert isinstance(res["compile_s"], float) and res["compile_s"] >= 0
    for key in ("reach@reference", "swap3@reference", "swap3-abrupt@reference"):
        assert runs[key]["max_tau_diff_vs_default"] <= 1e-8  # the same torques, to rounding
    rec = res["recording"]  # each run's p99, and how far two runs of one mode are apart
    run_p99 = [rec[m]["run_p99_s"] for m in ("record_off", "record_on")]
    assert [len(p) for p in run_p99] == [rec["pairs"]] * 2 == [2, 2]
    assert rec["p99_noise"] == pytest.approx(max(max(p) / min(p) - 1.0 for p in run_p99))
    assert len(rec["record_off"]["run_host_probe_us"]) == 2
    text = table(res)
    assert "two runs of one mode: up to" in text and "host probe" in text
    fl = res["floor"]  # the C floor beside swap3's loop tick, measured in this run
    assert 0 < fl["floor_tick_s"] < 1e-2 and 0 < fl["mj_step_python_s"] < 1e-2
    assert fl["loop_tick_p50_s"] == runs["swap3"]["loop_tick_p50_s"] > 0
    assert fl["loop_vs_floor"] == pytest.approx(fl["loop_tick_p50_s"] / fl["floor_tick_s"])
    # one floor sample after each of the 4 scenario runs; the floor is the least of them
    assert len(fl["floor_samples_s"]) == 4 and fl["floor_tick_s"] == min(fl["floor_samples_s"])
    assert "the least of 4 samples between the runs" in text
    assert "C floor of a Panda tick" in text
    parts = res["loop_parts"]  # swap3's loop tick split into its parts, medians
    assert parts["scenario"] == "swap3" and parts["ticks"] == 99
    assert all(parts[f"{p}_p50_us"] > 0 for p in ("plant_read", "controller", "plant_write",
                                                   "plant_step", "loop_rest", "loop"))
    assert "swap3's loop tick (no recording, medians, µs)" in text
    # as re-read from its --json file (non-finite -> null): the table still prints
    res["recording"]["p99_noise"] = math.nan
    reread = json.loads(dumps(res))
    assert reread["recording"]["p99_noise"] is None
    assert "two runs of one mode" not in table(reread) and "host probe" in table(reread)


def test_the_kernel_build_options_hold_through_the_build_and_are_restored(monkeypatch):
    """The loop vectorizer is off while the kernel builds, also when numba re-reads its
    configuration mid-build (it does whenever a NUMBA_* variable changes, as the build's own
    NUMBA_CACHE_DIR), and the environment and the configuration are restored after, also when
    the build fails."""
    import os

    from numba import njit
    from numba.core import config

    from hqp_bench.kernels import build as core

    monkeypatch.setattr(core.os, "environ", dict(core.os.environ))  # a private copy
    env_before = core.os.environ.get("NUMBA_LOOP_VECTORIZE")
    before = config.LOOP_VECTORIZE
    with core._build_options():
        assert not config.LOOP_VECTORIZE
        core.os.environ["NUMBA_HQP_TEST_MARKER"] = "1"  # a NUMBA_* change: numba reloads

        @njit(cache=False)
        def f(x):
            return x + 1

        assert f(1) == 2  # a compile: numba's config reload ran
        assert not config.LOOP_VECTORIZE
        core.os.environ.pop("NUMBA_HQP_TEST_MARKER")
    assert config.LOOP_VECTORIZE == before
    assert core.os.environ.get("NUMBA_LOOP_VECTORIZE") == env_before
    with pytest.raises(RuntimeError):
        with core._build_options():
            raise RuntimeError("a failed build")
    assert config.LOOP_VECTORIZE == before
    assert core.os.environ.get("NUMBA_LOOP_VECTORIZE") == env_before


def test_the_kernel_internal_functions_are_built_at_the_internal_level(monkeypatch):
    """While the kernel builds, a kernel function whose name starts with _ (called only by
    the kernel) compiles at INTERNAL_OPT; an entry, and a helper called by address (its own
    code is what runs: its module's CALLED_AT), at the level numba started with; and the
    level is restored after each compile and after the build."""
    from numba import njit
    from numba.core import config, event

    from hqp_bench.kernels import build as core

    monkeypatch.setattr(core, "KERNEL_MODULES", core.KERNEL_MODULES + (__name__,))
    seen = {}

    class Spy(event.Listener):
        def on_start(self, ev):
            seen[ev.data["dispatcher"].py_func.__name__] = int(config.OPT)

        def on_end(self, ev):
            pass

    base = int(config.OPT)
    _internal_probe, entry_probe = _probe_pair()

    @njit(cache=False)
    def _by_address_probe(x):
        return x - 1

    monkeypatch.setitem(globals(), "CALLED_AT", {"_by_address_probe": None})

    with core._build_options():
        with event.install_listener("numba:compile", Spy()):
            assert entry_probe(1) == 4
            assert _by_address_probe(1) == 0
        assert int(config.OPT) == base
    assert seen == {"entry_probe": base, "_internal_probe": min(core.INTERNAL_OPT, base),
                    "_by_address_probe": base}
    assert int(config.OPT) == base


def test_the_registered_cores_are_the_schema_s_cores():
    """HQP_CORES (the Core classes) and kernels.build.CORES (the names the schema and the CLI
    read without importing a core) name the same cores, the default first."""
    from hqp_bench.kernels.build import CORES
    from hqp_bench.qp.cores import HQP_CORES

    assert tuple(HQP_CORES) == CORES == ("compiled", "reference")
    for name, cls in HQP_CORES.items():
        assert cls.name == name


def test_both_cores_consume_one_problem_and_the_chain_hands_on_what_is_declined():
    """One HQPProblem solved by each core on its own (the same answer), and a FallbackChain
    whose first core declines: the next core answers and the hand-over is counted."""
    from hqp_bench.qp.compiled import CompiledCore
    from hqp_bench.qp.cores import FallbackChain, SolverSettings
    from hqp_bench.qp.problem import HQPProblem
    from hqp_bench.qp.reference import ReferenceCore

    rng = np.random.default_rng(2)
    A1, A2 = rng.normal(size=(3, 7)), rng.normal(size=(3, 7))
    b1, b2 = rng.normal(size=3), rng.normal(size=3)
    hard = Level(np.eye(7), -50 * np.ones(7), 50 * np.ones(7))
    problem = HQPProblem([Level.equality(A1, b1), Level.equality(A2, b2)], hard)
    settings = SolverSettings()
    comp, ref = CompiledCore(7, settings), ReferenceCore(7, settings)
    sc, sr = comp.solve(problem), ref.solve(problem)
    assert sc is not None and sc.ok and sr.ok
    np.testing.assert_allclose(sc.x, sr.x, rtol=0, atol=1e-12)
    assert sc.freedom == sr.freedom == [7, 4]

    class Declines:
        name = "declines"

        def solve(self, problem, slot=""):
            return None

    chain = FallbackChain([Declines(), ref])
    sol = chain.solve(problem)
    assert sol.ok and chain.handed_over == 1
    np.testing.assert_allclose(sol.x, sr.x, rtol=0, atol=0)
    with pytest.raises(RuntimeError, match="declined"):
        FallbackChain([Declines()]).solve(problem)
