"""The scaling benchmark's pieces (issue 18): generated chains, synthetic hierarchies, the CLI.

No test asserts a time: the benchmark's run here is tiny and only its structure is checked.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

import reference_hqp as R
from hqp_bench.runs import scaling
from hqp_bench.model import chain
from hqp_bench.cli.app import main
from hqp_bench.model.robot import RobotModel
from hqp_bench.qp.hqp import Level
from hqp_bench.scenario.loading import load_scenario

# ------------------------------------------------------------------------------ the chains


@pytest.mark.parametrize("n", chain.SHIPPED)
def test_committed_chain_files_are_what_the_generator_writes(n):
    assert chain.chain_path(n).read_text(encoding="utf-8") == chain.chain_mjcf(n)


@pytest.mark.parametrize("n", chain.SHIPPED)
def test_chain_loads_as_an_arm_with_an_ee_site_and_ready_pose(n):
    m = mujoco.MjModel.from_xml_path(str(chain.chain_path(n)))
    assert (m.nq, m.nv, m.nu, m.njnt) == (n, n, n, n)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee") >= 0
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(n)]
    assert names == [f"joint{k}" for k in range(1, n + 1)]
    np.testing.assert_allclose(np.abs(m.actuator_ctrlrange[:, 1]), chain.torque_limits(n))
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "ready")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key)
    mujoco.mj_forward(m, d)
    q = d.qpos
    assert np.all(q > m.jnt_range[:, 0]) and np.all(q < m.jnt_range[:, 1])
    # the ready pose holds itself within the limits and leaves the EE task well conditioned
    assert np.all(np.abs(d.qfrc_bias) < m.actuator_ctrlrange[:, 1])
    robot = RobotModel(m)
    robot.update(q, np.zeros(n))
    s = np.linalg.svd(robot.site_jacobian("ee"), compute_uv=False)
    assert s[-1] > 0.05
    assert robot.site_pose("ee")[0][2] > 0.2  # above the floor


def test_torque_limits_cover_the_worst_static_gravity_load():
    # independent of the formula: MuJoCo's gravity torque with the chain stretched horizontally
    n = 14
    m = chain.load_chain(n)
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0
    d.qpos[1] = np.pi / 2  # joint 2 bends the (straight, vertical) chain to the horizontal
    mujoco.mj_forward(m, d)
    limits = chain.torque_limits(n)
    assert np.all(np.abs(d.qfrc_bias[1:]) <= limits[1:] / chain.TORQUE_MARGIN + 1e-6)
    assert abs(d.qfrc_bias[1]) > 0.4 * limits[1]


@pytest.mark.parametrize("n", [7, 28])
def test_chain_inverse_dynamics_match_mujoco(n):
    m = mujoco.MjModel.from_xml_path(str(chain.chain_path(n)))
    robot = RobotModel(m)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)  # random poses hit the floor
    rng = np.random.default_rng(n)
    d = mujoco.MjData(m)
    for _ in range(3):
        q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        qd = rng.normal(0.0, 0.5, n)
        qdd = rng.normal(0.0, 2.0, n)
        robot.update(q, qd)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(robot.inverse_dynamics(qdd), d.qfrc_inverse,
                                   rtol=1e-9, atol=1e-9)


def test_chain_generator_rejects_bad_sizes():
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ValueError, match="n must be an integer >= 2"):
            chain.chain_mjcf(bad)


@pytest.mark.parametrize("name", ["chain7_reach", "chain14_swap3", "chain28_swap3"])
def test_scaling_scenarios_validate(name):
    sc = load_scenario(chain.MODELS_DIR.parent / "scenarios" / "scaling" / f"{name}.yaml")
    assert sc.model_path.name == f"chain{name.split('_')[0][5:]}.xml"


@pytest.mark.slow
def test_chain14_reach_runs_smoothly():
    from hqp_bench.runs.runner import run_scenario

    r = run_scenario(chain.MODELS_DIR.parent / "scenarios" / "scaling" / "chain14_reach.yaml",
                     record=False, duration=0.5)
    assert not r.trace.error
    assert r.metrics.max_dtau < 1.0  # Nm per tick: no jump
    assert r.trace.ee_pos[r.trace.n_ticks - 1][0] > r.trace.ee_pos[0][0] + 0.005  # moving +x


# ------------------------------------------------------------------------------ hierarchies


def _triplets(problem: scaling.Problem):
    return [(lv.A, lv.lower, lv.upper) for lv in problem.levels()]


@pytest.mark.parametrize("n,L,ineq", [(7, 3, False), (7, 2, True), (14, 3, True), (7, 12, False)])
def test_synthetic_hierarchies_agree_with_the_reference_on_every_backend_and_core(n, L, ineq):
    problem = scaling.synthetic_problem(n, L, ineq, variants=2)[1]
    hard = problem.hard_level()
    x_ref, _ = R.solve_lexicographic(_triplets(problem), (hard.A, hard.lower, hard.upper))
    for core in scaling.available_cores():
        for backend in scaling.BACKENDS:
            x = scaling.solve_once(problem, "inequality" if ineq else "equality", core, backend)
            np.testing.assert_allclose(x, x_ref, atol=1e-6 * (1 + np.abs(x_ref).max()),
                                       err_msg=f"{core}/{backend}")


def test_inequality_variant_is_active_and_hard_rows_are_not():
    problem = scaling.synthetic_problem(14, 3, True, variants=1)[0]
    x = scaling.solve_once(problem, "inequality")
    lim = problem.levels()[0]
    assert np.sum(lim.A @ x >= lim.upper - 1e-9) >= 1  # some joint-limit rows bind
    hard = problem.hard_level()
    tau = hard.A @ x
    assert np.all(tau > hard.lower) and np.all(tau < hard.upper)


@pytest.mark.parametrize("ineq", [False, True])
def test_transition_tick_at_its_ends_is_the_plain_cascade(ineq):
    # β = 1 of the swap's blended cascade is the new stack, β = 0 the old one (eq. 17)
    from hqp_bench.transition.plans import TransitionPlan
    from hqp_bench.transition.program_solver import ProgramSolver
    from hqp_bench.transition.solver import CascadeSolver
    from hqp_bench.transition.specs import blended_spec

    problem = scaling.synthetic_problem(7, 5, ineq, variants=1)[0]
    names = problem.names()
    new = list(names)
    top = 1 if ineq else 0
    new[top + 1], new[top + 2] = new[top + 2], new[top + 1]
    plan = TransitionPlan.build(names, new)
    by_name = problem.task_levels()
    compiled = ProgramSolver(scaling.make_hqp(7, "compiled"), problem.hard_level(),
                             by_name.__getitem__)
    for s, order in ((0.0, names), (1.0, new)):
        hqp = scaling.make_hqp(7)
        cs = CascadeSolver(hqp, problem.hard_level(), lambda e: by_name[e.task])
        x = cs.solve(blended_spec(plan, s)).x
        plain = scaling.make_hqp(7).solve([by_name[k] for k in order], problem.hard_level()).x
        np.testing.assert_allclose(x, plain, atol=1e-8)
        tick = compiled.solve(lambda b: [blended_spec(plan, b)], s)  # the compiled core's
        np.testing.assert_allclose(tick.states[0].x, plain, atol=1e-8)
    kind = "transition_inequality" if ineq else "transition"
    mid = scaling.solve_once(problem, kind)
    assert np.all(np.isfinite(mid))
    np.testing.assert_allclose(scaling.solve_once(problem, kind, "compiled"), mid, atol=1e-8)


def test_fit_recovers_known_exponents():
    pts = [{"n": n, "levels": L, "kind": "equality", "core": "c", "backend": "b",
            "tick_mean_s": 1e-9 * L ** 1.0 * n ** 3.0} for n in (7, 14, 28, 56) for L in (1, 2, 4)]
    (f,) = scaling.fits(pts)
    assert f["exponent_n"] == pytest.approx(3.0) and f["exponent_levels"] == pytest.approx(1.0)
    assert f["exponent_n_range"] == pytest.approx([3.0, 3.0])


def test_lapack_floor_runs_the_same_factorisations():
    problem = scaling.synthetic_problem(14, 3, False, variants=1)[0]
    assert scaling.lapack_floor(problem, reps=2) > 0.0


def test_the_naive_cascade_reaches_the_hierarchy_s_residuals():
    """The equality baseline of issue 35 (one warm-started proxsuite QP a level, the levels
    above held at their values): each level's residual that of the exact cascade to
    proxsuite's default accuracy (a level not held would be off by its whole residual, O(1)),
    and timed as a point is."""
    from hqp_bench.runs.scaling_timing import NaiveCascade, naive_cascade_point

    problems = scaling.synthetic_problem(14, 3, False, variants=3)
    naive = NaiveCascade(14, 3)
    exact = scaling.make_hqp(14)
    for p in problems:
        x, xe = naive.solve(p), exact.solve(p.levels(), p.hard_level()).x
        M, lo, hi = p.hard
        assert np.all(M @ x >= lo - 1e-4) and np.all(M @ x <= hi + 1e-4)
        tol = 1e-5 * (1.0 + np.abs(xe).max())  # eps_abs 1e-5 on a solution of |x| ~ 1e3
        for A, b in p.tasks:
            r, re = np.linalg.norm(A @ x - b), np.linalg.norm(A @ xe - b)
            assert abs(r - re) < tol + 1e-4 * re  # (a lower level's 408 within 0.03)
    point = naive_cascade_point(14, 3, budget=0.0, min_reps=3, max_reps=3)
    assert point["reps"] == 3 and 0.0 < point["tick_p50_s"] <= point["tick_mean_s"] * 3
    if "compiled" in scaling.available_cores():
        assert point["max_residual_vs_compiled"] < 0.1


def test_targets_report_the_inequality_and_baseline_verdicts():
    """The issue-35 lines of the targets, from a result made up to meet some and miss others."""
    def pt(n, L, kind, mean, backend_qp=0.0, backend="proxsuite"):
        return {"n": n, "levels": L, "kind": kind, "core": "compiled", "backend": backend,
                "tick_mean_s": mean, "tick_p50_s": mean, "backend_qp_per_solve": backend_qp}

    result = {"scaling": [pt(28, 5, "inequality", 0.8e-3), pt(56, 5, "inequality", 6e-3, 0.5),
                          pt(56, 3, "equality", 1e-3)],
              "fit": {"core": "compiled", "backend": "proxsuite", "series": [
                  {"core": "compiled", "backend": "proxsuite", "kind": "inequality",
                   "exponent_n": 2.5, "exponent_n_range": [2.0, 3.0]}]},
              "naive_cascade": [{"n": 56, "levels": 3, "tick_mean_s": 2e-3,
                                 "max_residual_vs_compiled": 1e-5}]}
    verdicts = {label: verdict for label, _, verdict in scaling.targets(result)}
    assert verdicts["inequality: backend QPs per solve 0 at every point (compiled core)"] == "missed"
    assert verdicts["inequality n = 28, 5 levels <= 1 ms"] == "met"
    assert verdicts["inequality n = 56, 5 levels <= 5 ms"] == "missed"
    assert verdicts["inequality exponent in n <= 3.2 (n >= 14)"] == "met"
    assert verdicts["equality n = 56, 3 levels faster than a naive cascade of warm-started "
                    "proxsuite QPs"] == "met"


# ------------------------------------------------------------------------------ DAQP


def test_daqp_solves_our_hierarchy_with_even_soft_weights_and_another_without():
    """DAQP's hierarchical mode on the public API's problems (n = 7, 3 levels under the
    torque rows): with every row's soft weight equal it is our cascade to its tolerances
    (measured 1.0e-7 without binding limits, 2.5e-8 with two torque rows at a bound: atol
    1e-6); its documented call scales each row to unit norm, so it answers the hierarchy of
    the row-normalised levels (within 1e-6 of our solve of those) and not ours (4.4 apart)."""
    pytest.importorskip("daqp")
    from hqp_bench.runs.scaling_daqp import DaqpHierarchy, binding_problems

    free = scaling.synthetic_problem(7, 3, False, variants=3)
    bind = binding_problems(free)
    hqp = scaling.make_hqp(7, "compiled")
    for problems, at_bound in ((free, False), (bind, True)):
        dq = DaqpHierarchy(problems[0])
        for p in problems:
            hard = p.hard_level()
            ours = hqp.solve(p.levels(), hard).x
            tau = hard.A @ ours
            assert np.any((tau <= hard.lower + 1e-9) | (tau >= hard.upper - 1e-9)) == at_bound
            x, flag = dq.solve_weighted(*dq.arrays(p))
            assert flag > 0
            np.testing.assert_allclose(x, ours, rtol=0, atol=1e-6)
            x, flag = dq.solve(*dq.arrays(p))
            assert flag > 0 and np.abs(x - ours).max() > 1.0
            unit = []
            for lvl in p.levels():
                s = np.linalg.norm(lvl.A, axis=1)
                unit.append(Level.equality(lvl.A / s[:, None], lvl.lower / s))
            np.testing.assert_allclose(x, hqp.solve(unit, hard).x, rtol=0, atol=1e-6)


def test_lost_level_names_the_first_level_whose_residual_grew():
    rng = np.random.default_rng(4)
    A1, A2 = rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
    levels = [Level.equality(A1, np.zeros(2), "a"), Level.equality(A2, np.ones(2), "b")]
    x = scaling.make_hqp(4).solve(levels).x
    from hqp_bench.runs.scaling_daqp import lost_level

    assert lost_level(levels, x, x) == (None, 0.0)
    k, by = lost_level(levels, x + 1e-3 * rng.normal(size=4), x)
    assert k == 0 and by > 0.0
    null = np.linalg.svd(A1)[2][2:]  # moving in level a's null space: only b can change
    k, by = lost_level(levels, x + 0.1 * null[0], x)
    assert k == 1 and by > 0.0  # x is b's optimum within a's null space


def test_daqp_comparison_reports_each_set_and_way():
    pytest.importorskip("daqp")
    from hqp_bench.runs.scaling_daqp import WAYS, daqp_comparison

    r = daqp_comparison(reps=8)
    assert r["installed"] and r["version"]
    free, bind = r["sets"]
    assert (free["set"], bind["set"]) == ("limits free", "limits binding")
    assert free["bound_rows"] == 0 < bind["bound_rows"]
    for row in (free, bind):
        assert all(0.0 < row[f"{w}_s"] < 1.0 for w in ("ours",) + WAYS)
        assert row["daqp_weighted_max_dx"] < 1e-6 and row["daqp_weighted_lost_level"] is None
        assert row["daqp_max_dx"] > 1.0 and row["daqp_lost_by"] > 0.0
        assert row["ours_violation"] < 1e-9 and row["daqp_weighted_violation"] < 1e-6
    assert free["daqp_lost_level"] == "T2" and bind["daqp_lost_level"] == "T1"
    from hqp_bench.runs.scaling_report import daqp_lines

    lines = "\n".join(daqp_lines(r))
    assert "limits binding (" in lines and "loses T1's optimum" in lines


def test_without_daqp_the_bench_says_so_and_goes_on(monkeypatch, capsys):
    import sys

    from hqp_bench.runs.scaling_daqp import daqp_comparison

    monkeypatch.setitem(sys.modules, "daqp", None)  # import daqp raises ImportError
    assert daqp_comparison() == {"installed": False}
    code = main(["bench", "--scaling", "--sizes", "7", "--levels", "1", "--budget", "0",
                 "--quiet", "--backend", "quadprog"])
    assert code == 0
    out = capsys.readouterr().out
    assert "DAQP: not installed (the optional extra: pip install 'hqp-bench[bench]')" in out
    assert "targets (this run):" in out and "faster than DAQP" not in out


# ------------------------------------------------------------------------------ the CLI


def test_bench_scaling_writes_json_with_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "s.json"
    png = tmp_path / "s.png"
    code = main(["bench", "--scaling", "--sizes", "7,14,28", "--levels", "1,3", "--budget", "0",
                 "--json", str(out), "--plot", str(png), "--quiet", "--backend", "quadprog"])
    assert code == 0
    data = json.loads(out.read_text())
    pts = data["scaling"]
    kinds = {p["kind"] for p in pts}
    assert kinds == {"equality", "inequality", "transition", "transition_inequality"}
    for p in pts:
        assert {"n", "levels", "kind", "backend", "core", "tick_mean_s", "tick_p99_s"} <= set(p)
        assert p["ok"] and p["max_dx_vs_first"] < 1e-6
    assert len(pts) == len(scaling.available_cores()) * (3 * 2 * 2 + 2)
    assert {"exponent_n", "exponent_levels"} <= set(data["fit"])
    assert png.stat().st_size > 1000
    printed = capsys.readouterr().out
    assert "exponent in L" in printed
    api = data["public_api"]  # the public solver API beside the kernel call it wraps
    keys = ("solve_fresh_s", "solve_prebuilt_s", "prepared_s", "prepared_views_s",
            "kernel_call_s", "kernel_bare_s")
    assert all(0.0 < api[k] < 1.0 for k in keys) and api["n"] == 7 and api["levels"] == 3
    assert api["prepared_vs_kernel"] == pytest.approx(api["prepared_s"] / api["kernel_call_s"])
    assert api["views_vs_kernel"] == pytest.approx(api["prepared_views_s"] / api["kernel_call_s"])
    assert api["views_vs_bare"] == pytest.approx(api["prepared_views_s"] / api["kernel_bare_s"])
    assert "public API (n = 7, 3 levels" in printed
    assert "HierarchicalQP.solve (n = 7, 3 levels, torque limits) <= 1.2x the kernel call" in printed
    if "compiled" in scaling.available_cores():  # the transition tick against its like
        pp = data["plain_program"]
        assert 0.0 < pp["tick_mean_s"] < 1.0 and pp["qp_per_solve"] == 2.0 and pp["ok"]
        assert pp["max_dx_vs_plain"] < 1e-9  # the plain cascade: HierarchicalQP.solve's x
        assert "the plain cascade through the same tick program" in printed
    if data["daqp"]["installed"]:  # DAQP beside it, in the same run
        assert [r["set"] for r in data["daqp"]["sets"]] == ["limits free", "limits binding"]
        assert f"DAQP {data['daqp']['version']} hierarchical mode" in printed
        assert "faster than DAQP's hierarchical mode" in printed
    else:
        assert "DAQP: not installed" in printed


@pytest.mark.parametrize("args,msg", [
    (["--sizes", "7,x"], "--sizes '7,x': give comma-separated integers"),
    (["--levels", "0"], "--levels '0': every value must be an integer >= 1"),
    (["--budget", "-1"], "--budget -1.0: must be a number of seconds >= 0"),
    (["--json", "/nonexistent/dir/s.json"], "--json /nonexistent/dir/s.json: directory"),
    (["--scenario", "swap3"], "--scaling times synthetic hierarchies"),
    (["--sizes", "7", "--levels", "1,3", "--plot", "x.png"],
     "--plot x.png: the figure's lines need at least two --sizes and two --levels"),
])
def test_bench_scaling_bad_input_exits_2_with_one_line(args, msg, capsys):
    assert main(["bench", "--scaling", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1


def test_bench_scaling_plots_two_sizes_and_says_why_there_is_no_fit(tmp_path, capsys):
    """Two sizes and two level counts draw the figure; the fit in n needs two sizes >= 14, and
    the table says so under its heading rather than leaving it empty."""
    png = tmp_path / "s.png"
    assert main(["bench", "--scaling", "--core", "reference", "--sizes", "7,14", "--levels",
                 "1,3", "--budget", "0", "--plot", str(png), "--quiet", "--backend",
                 "quadprog"]) == 0
    captured = capsys.readouterr()
    assert png.stat().st_size > 1000 and f"plot: {png}" in captured.out
    assert "needs" not in captured.err
    heading = captured.out.split("fitted exponents", 1)[1].splitlines()
    assert heading[1].startswith("  none: a fit needs two sizes n >= 14") and "n 7, 14" in heading[1]


def test_a_chain_recording_names_its_model_for_the_viewer(tmp_path):
    from hqp_bench.io.record import load
    from hqp_bench.runs.runner import run_scenario
    from hqp_bench.viz.arm import resolve_model as _resolve_model

    r = run_scenario(chain.MODELS_DIR.parent / "scenarios" / "scaling" / "chain7_reach.yaml",
                     out=tmp_path, duration=0.01)
    tr = load(r.path)
    assert tr.meta["model_path"] == "models/chain7.xml"
    assert _resolve_model(tr.meta, None).resolve() == chain.chain_path(7).resolve()


def test_every_core_is_timed_and_builds_the_core_it_names():
    from hqp_bench.kernels.build import CORES

    assert scaling.available_cores() == tuple(CORES)
    for core in CORES:
        assert scaling.make_hqp(7, core, "quadprog").core == core


def test_bench_scaling_times_only_the_cores_asked_for(tmp_path):
    out = tmp_path / "s.json"
    assert main(["bench", "--scaling", "--core", "reference", "--sizes", "7", "--levels", "1",
                 "--budget", "0", "--json", str(out), "--quiet", "--backend", "quadprog"]) == 0
    assert {p["core"] for p in json.loads(out.read_text())["scaling"]} == {"reference"}
