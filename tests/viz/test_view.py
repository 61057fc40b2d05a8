"""Rerun conversion (hqp_bench.viz.view and its parts): entity paths, row counts, 3D geometry, CLI entry."""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hqp_bench.viz import view
from hqp_bench.viz import arm
from hqp_bench.viz import blueprint as layout
from hqp_bench.viz import logger

from hqp_bench.io import record
from hqp_bench.control.controller import Event
from hqp_bench.model.robot import DEFAULT_MODEL
from hqp_bench.signals.trace import Trace


@pytest.fixture(scope="module")
def reach() -> Trace:
    from hqp_bench.runs.demo import reach_demo

    tr = reach_demo(duration=0.5)
    tr.events = [Event(0.1, "transition_start", "ee -> ee < posture"),
                 Event(0.2, "transition_end", "ee -> ee < posture"),
                 Event(0.3, "saturation", "joint4")]
    return tr


def _rrd_rows(path: Path) -> tuple[dict[str, int], dict[str, int], list]:
    """Temporal and static row counts per entity path, as Rerun itself reads the .rrd."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    temporal: dict[str, int] = defaultdict(int)
    static: dict[str, int] = defaultdict(int)
    for ch in reader.stream():
        if ch.is_static:
            static[ch.entity_path] += ch.num_rows
        else:
            assert ch.timeline_names == ["sim_time"], ch.entity_path
            temporal[ch.entity_path] += ch.num_rows
    return dict(temporal), dict(static), reader.blueprints()


def _column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    from rerun.chunk import RrdReader

    times, values = [], []
    for ch in RrdReader(path).stream():
        if ch.entity_path == entity and not ch.is_static:
            rb = ch.to_record_batch()
            times.extend(rb.column("sim_time").cast("int64").to_pylist())
            values.extend(rb.column(component).to_pylist())
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def _blueprint_views(path: Path) -> set[tuple[str, str]]:
    """(view class, view name) of the views in the .rrd's blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    views: dict[str, dict[str, str]] = defaultdict(dict)
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb = ch.to_record_batch()
        for col, key in (("ViewBlueprint:class_identifier", "cls"),
                         ("ViewBlueprint:display_name", "name")):
            if col in rb.schema.names:
                views[ch.entity_path][key] = rb.column(col).to_pylist()[-1][0]
    return {(v.get("cls", ""), v.get("name", "")) for v in views.values()}


def _decimated(n: int, dt: float) -> int:
    step = max(1, int(round(1.0 / (layout.VIEW_HZ * dt))))
    idx = np.arange(0, n, step)
    return len(idx) + (idx[-1] != n - 1)


def test_two_runs_overlaid_in_one_rrd(reach, tmp_path):
    other = Trace.__new__(Trace)
    other.__dict__.update(reach.__dict__)
    other.beta = reach.beta.copy()
    other.beta[:300, 1] = np.nan  # posture not in use at first
    other.events = []
    out = tmp_path / "x.rrd"
    res = view.build_recording([("with transition", reach), ("without", other)], save=out)
    assert res["path"] == out and out.stat().st_size > 0 and res["warnings"] == []
    temporal, static, blueprints = _rrd_rows(out)
    assert len(blueprints) == 1
    N = reach.n_ticks
    for label in ("with_transition", "without"):
        b = f"/runs/{label}"
        for i in range(1, 8):
            assert temporal[f"{b}/torque/joint{i}"] == N
            assert temporal[f"{b}/torque_change/joint{i}"] == N - 1
            assert temporal[f"{b}/joints/q{i}"] == N
            assert temporal[f"{b}/joints/q{i}/hard_min"] == 2
            assert temporal[f"{b}/joints/q{i}/hard_max"] == 2
        assert temporal[f"{b}/activation/ee"] == N
        assert temporal[f"{b}/task_error/ee"] == N
        for name in ("manipulability", "controller_time", "ee_error", "in_transition"):
            assert temporal[f"{b}/{name}"] == N
        assert f"{b}/obstacle_distance" not in temporal  # all NaN: no obstacles
        n3 = _decimated(N, reach.dt)
        for body in ("link0", "link1", "link7", "hand"):
            assert temporal[f"{b}/arm/{body}"] == n3
            assert static[f"{b}/arm/{body}/geoms/capsules"] == 1
        assert temporal[f"{b}/ee_target"] == n3
        assert static[f"{b}/ee_path"] == 1 and static[f"{b}/ee_target_path"] == 1
    views = _blueprint_views(out)
    key = "  —  blue: with transition  ·  orange: without"
    names = {name for _, name in views}
    assert ("3D", "Arm — with transition (blue, solid) · without (orange ghost)") in views
    # one events table for both runs (each row's text names its run)
    assert [v for v in views if v[0] == "TextLog"] == [
        ("TextLog", "Events (each row: time, run, event)")]
    for title in ("τ joint1 [N m]", "Δτ joint7 [N m]", "β ee", "task error posture",
                  "Manipulability (Yoshikawa)", "EE position error [m]"):
        assert title + key in names, title
    assert (f"Controller time per tick [ms]{key}   (grey: the 0.5 ms budget; host stalls "
            f"above 1 ms leave the plot)") in names
    # each run's largest step in the title: a small one is hidden under a large one
    peak = float(np.abs(np.diff(reach.tau[:N], axis=0)).max())
    assert any(n.startswith(f"Largest |Δτ| per tick [N m]  —  blue: with transition "
                            f"{peak:.3g}  ·  orange: without {peak:.3g}   (over the joints")
               for n in names), names
    assert any(n.startswith("Torque rate [N m/s]" + key) for n in names)
    assert not any("obstacle" in n for n in names)  # no obstacle data in these runs
    # 2 continuity + 7 τ + 7 Δτ + 2×2 tasks + in transition + 7 q + 3 diagnostics
    assert sum(cls == "TimeSeries" for cls, _ in views) == 2 + 7 + 7 + 4 + 1 + 7 + 3
    assert temporal["/runs/without/activation/posture"] == N - 300  # NaN rows left out
    assert temporal["/runs/with_transition/events"] == 3
    assert "/runs/without/events" not in temporal

    # values and times as Rerun reads them back
    t, tau = _column(out, "/runs/with_transition/torque/joint4", "Scalars:scalars")
    np.testing.assert_array_equal(np.array([v[0] for v in tau]), reach.tau[:, 3])
    np.testing.assert_array_equal(t, np.round(reach.t * 1e9).astype(np.int64))
    _, dtau = _column(out, "/runs/with_transition/torque_change/joint4", "Scalars:scalars")
    np.testing.assert_allclose([v[0] for v in dtau], np.diff(reach.tau[:, 3]))
    t, flag = _column(out, "/runs/with_transition/in_transition", "Scalars:scalars")
    flag = np.array([v[0] for v in flag])
    inside = (reach.t >= 0.1 - 1e-12) & (reach.t < 0.2 - 1e-12)
    np.testing.assert_array_equal(flag, inside.astype(float))
    t, text = _column(out, "/runs/with_transition/events", "TextLog:text")
    assert text[0] == ["   0.100 s  with transition  transition_start: ee -> ee < posture"]
    assert t[2] == 300_000_000


def test_arm_geometry_matches_mujoco(reach):
    """Capsule end points from the logged body poses + body-frame specs = MuJoCo's geoms."""
    geom = arm.ArmGeometry(DEFAULT_MODEL)
    m = geom.model
    qidx = geom.qpos_index(reach.joint_names)
    q = reach.q[[0, reach.n_ticks - 1]] + np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.2, 0.6])
    pos, quat = geom.poses(q, qidx)
    d = mujoco.MjData(m)
    for k in range(len(q)):
        d.qpos[qidx] = q[k]
        mujoco.mj_kinematics(m, d)
        for bi, b in enumerate(geom.arm_bodies):
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, np.r_[quat[k, bi, 3], quat[k, bi, :3]])
            R = R.reshape(3, 3)
            gs = [g for g in geom.arm_geoms if m.geom_bodyid[g] == b]
            spec = geom.geom_specs(gs, world=False)["capsules"]
            for j, g in enumerate(gs):
                qr = np.empty(9)
                qv = spec["quaternions"][j]
                mujoco.mju_quat2Mat(qr, np.r_[qv[3], qv[:3]])
                axis = R @ qr.reshape(3, 3)[:, 2]
                start = pos[k, bi] + R @ spec["translations"][j]
                end = start + axis * spec["lengths"][j]
                half = m.geom_size[g, 1]
                z = d.geom_xmat[g].reshape(3, 3)[:, 2]
                np.testing.assert_allclose(start, d.geom_xpos[g] - half * z, atol=1e-9)
                np.testing.assert_allclose(end, d.geom_xpos[g] + half * z, atol=1e-9)
                assert spec["radii"][j] == m.geom_size[g, 0]
    assert geom.obstacle_geoms == []  # the floor plane is not an obstacle


def test_obstacles_and_soft_limits(reach, tmp_path):
    xml = DEFAULT_MODEL.read_text().replace(
        "</worldbody>",
        '<body name="table" pos="0.5 0 0.2"><geom name="tabletop" type="box" size="0.2 0.3 0.02"/>'
        '</body><geom name="ball" type="sphere" size="0.05" pos="0.4 0.2 0.5"/></worldbody>')
    model = tmp_path / "with_obstacles.xml"
    model.write_text(xml)
    tr = Trace.__new__(Trace)
    tr.__dict__.update(reach.__dict__)
    lo, hi = np.full(7, -1.0), np.full(7, 1.0)
    tr.meta = {"model_path": str(model),
               "soft_limits": {"q_min": lo.tolist(), "q_max": hi.tolist()},
               "obstacles": [{"name": "extra", "type": "sphere", "pos": [0.3, -0.3, 0.4],
                              "size": 0.04}]}
    tr.min_obstacle_distance = np.linspace(0.3, 0.1, reach.n_ticks)
    geom = arm.ArmGeometry(model)
    names = [mujoco.mj_id2name(geom.model, mujoco.mjtObj.mjOBJ_GEOM, g)
             for g in geom.obstacle_geoms]
    assert sorted(names) == ["ball", "tabletop"]
    specs = geom.geom_specs(geom.obstacle_geoms, world=True)
    np.testing.assert_allclose(sorted(map(tuple, specs["boxes"]["centers"])), [(0.5, 0, 0.2)])
    np.testing.assert_allclose(specs["ellipsoids"]["half_sizes"], [[0.05] * 3])

    out = tmp_path / "obst.rrd"
    res = view.build_recording([("obst", tr)], save=out)
    temporal, static, _ = _rrd_rows(out)
    assert static["/runs/obst/obstacles/ball"] == 1
    assert static["/runs/obst/obstacles/tabletop"] == 1
    assert static["/runs/obst/obstacles/extra"] == 1
    assert temporal["/runs/obst/obstacle_distance"] == reach.n_ticks
    assert temporal["/runs/obst/joints/q3/soft_min"] == 2
    assert temporal["/runs/obst/joints/q3/soft_max"] == 2
    _, v = _column(out, "/runs/obst/joints/q3/soft_max", "Scalars:scalars")
    assert v == [[1.0], [1.0]]
    assert "runs/obst/obstacles/ball" in res["entities"]


SCENARIO = """
name: demo
model: panda
obstacles:
  - {name: ball, type: sphere, pos: [0.4, 0.2, 0.5], radius: 0.05}
  - {name: pole, type: capsule, from: [0.5, -0.3, 0.0], to: [0.5, -0.3, 0.6], radius: 0.03}
  - {name: shelf, type: box, pos: [0.6, 0, 0.3], size: [0.1, 0.2, 0.01], euler_deg: [0, 0, 30]}
avoidance:
  joint_limits:
    soft_limits_deg:
      joint1: [-10, 10]
"""


def test_obstacles_and_soft_limits_from_the_scenario_yaml(reach, tmp_path):
    """The scenario compiles its obstacles into the model at run time; the view reads them
    (and the soft limits, in degrees by joint name) from the scenario text in meta."""
    tr = Trace.__new__(Trace)
    tr.__dict__.update(reach.__dict__)
    tr.meta = {"scenario": SCENARIO}
    path = record.write_mcap(tr, tmp_path / "scen.mcap")
    out = tmp_path / "scen.rrd"
    assert view.view_main([str(path)], str(out)) == 0
    temporal, static, _ = _rrd_rows(out)
    for name in ("ball", "pole", "shelf"):
        assert static[f"/runs/scen/obstacles/{name}"] == 1
    _, v = _column(out, "/runs/scen/joints/q1/soft_max", "Scalars:scalars")
    np.testing.assert_allclose([x[0] for x in v], [np.radians(10)] * 2)
    assert "/runs/scen/joints/q2/soft_max" not in temporal  # joint 2 has no soft limit
    assert temporal["/runs/scen/joints/q2/hard_max"] == 2


def test_missing_model_only_drops_the_3d_view(reach, tmp_path):
    out = tmp_path / "nomodel.rrd"
    res = view.build_recording([("r", reach)], save=out, model_path=tmp_path / "nope.xml")
    assert any("nope.xml" in w for w in res["warnings"])
    temporal, _, _ = _rrd_rows(out)
    assert temporal["/runs/r/torque/joint1"] == reach.n_ticks
    assert not any("/arm/" in k for k in temporal)


def test_view_main_from_mcap_files(reach, tmp_path, capsys):
    a = record.write_mcap(reach, tmp_path / "a" / "run.mcap")
    b = record.write_mcap(reach, tmp_path / "b" / "run.mcap")  # same stem: gets a suffix
    c = record.write_mcap(reach, tmp_path / "no transition.mcap")
    out = tmp_path / "out.rrd"
    assert view.view_main([str(a), str(b), str(c)], str(out)) == 0
    assert "wrote" in capsys.readouterr().out
    temporal, _, blueprints = _rrd_rows(out)
    for label in ("run", "run-2", "no_transition"):
        assert temporal[f"/runs/{label}/torque/joint1"] == reach.n_ticks
    assert blueprints


def test_view_main_bad_inputs(reach, tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_text("not an mcap")
    good = record.write_mcap(reach, tmp_path / "good.mcap")
    cases = [([str(tmp_path / "missing.mcap")], str(tmp_path / "o.rrd"), "missing.mcap"),
             ([str(junk)], str(tmp_path / "o.rrd"), "not an MCAP"),
             ([], str(tmp_path / "o.rrd"), "no MCAP files"),
             ([str(good)], str(tmp_path / "o.png"), ".rrd")]
    for paths, save, what in cases:
        assert view.view_main(paths, save) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o.rrd").exists()
    with pytest.raises(ValueError, match="no runs"):
        view.build_recording([], save=tmp_path / "z.rrd")
    with pytest.raises(ValueError, match="unique"):
        view.build_recording([("a b", reach), ("a_b", reach)], save=tmp_path / "z.rrd")


def test_convert_speed(reach, tmp_path):
    """10 s at 2 kHz (20,000 ticks) converts well within a few seconds."""
    reps = 20
    N = reach.n_ticks * reps
    big = Trace(joint_names=reach.joint_names, task_names=reach.task_names, capacity=N,
                dt=reach.dt)
    for k, v in reach.__dict__.items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (reach.n_ticks,):
            getattr(big, k)[:] = np.concatenate([v] * reps)
    big.t[:] = np.arange(N) * reach.dt
    big.stacks, big.n_ticks = list(reach.stacks), N
    t0 = time.perf_counter()
    view.build_recording([("big", big)], save=tmp_path / "big.rrd")
    elapsed = time.perf_counter() - t0
    assert elapsed < 8.0, elapsed
    temporal, _, _ = _rrd_rows(tmp_path / "big.rrd")
    assert temporal["/runs/big/torque/joint7"] == N


# ----------------------------------------------------------------------- torque continuity
def test_continuity_series_are_the_largest_step_per_tick(reach, tmp_path):
    """continuity/max_abs_dtau is max_i |τ_i[k] - τ_i[k-1]| at every tick k ≥ 1 (a numpy
    reference), torque_rate is it over dt, and the Panda limit is a constant 1,000 N m/s."""
    tr = Trace.__new__(Trace)
    tr.__dict__.update(reach.__dict__)
    tr.tau = reach.tau.copy()
    tr.tau[200:, 2] -= 50.0  # an abrupt −50 N m step on joint 3 at tick 200
    out = tmp_path / "c.rrd"
    view.build_recording([("r", tr)], save=out)
    ref = np.abs(np.diff(tr.tau, axis=0)).max(axis=1)
    t, v = _column(out, "/runs/r/continuity/max_abs_dtau", "Scalars:scalars")
    np.testing.assert_array_equal([x[0] for x in v], ref)
    np.testing.assert_array_equal(t, np.round(tr.t[1:] * 1e9).astype(np.int64))
    assert v[199][0] == ref[199] > 49.0  # the step, at its tick
    _, rate = _column(out, "/runs/r/continuity/torque_rate", "Scalars:scalars")
    np.testing.assert_allclose([x[0] for x in rate], ref / tr.dt)
    _, lim = _column(out, "/runs/r/continuity/torque_rate_limit", "Scalars:scalars")
    assert lim == [[1000.0], [1000.0]]
    # one ▶ per transition start, one ◀ per end, at the events' times, over the data
    t, v = _column(out, "/runs/r/continuity/transition_start", "Scalars:scalars")
    assert t.tolist() == [100_000_000] and v[0][0] > ref.max()
    t, _ = _column(out, "/runs/r/continuity/transition_end", "Scalars:scalars")
    assert t.tolist() == [200_000_000]


def test_block_peaks_keep_every_largest_step():
    """The live stream's thinning keeps, per block of ticks and per column, the value of
    largest magnitude (sign included), against a loop reference; blocks are aligned to tick
    multiples so batches can split anywhere."""
    rng = np.random.default_rng(1)
    values = rng.normal(size=(95, 3))
    idx = np.arange(7, 102)
    got_idx, got = logger._block_peaks(idx, values, 10)
    ref_idx, ref = [], []
    for b in range(idx[0] // 10, idx[-1] // 10 + 1):
        rows = np.flatnonzero(idx // 10 == b)
        ref_idx.append(idx[rows[0]])
        ref.append([values[rows, j][np.argmax(np.abs(values[rows, j]))] for j in range(3)])
    assert got_idx.tolist() == ref_idx
    np.testing.assert_array_equal(got, ref)
    same_idx, same = logger._block_peaks(idx, values, 1)
    assert same_idx is idx and same is values


def test_views_without_data_are_left_out(reach):
    """Obstacle distance only with obstacle data; manipulability and EE error only with an
    EE task; task views only for the tasks that have data; one events table for all runs."""
    import rerun.blueprint as rrb

    no_ee = Trace.__new__(Trace)
    no_ee.__dict__.update(reach.__dict__)
    no_ee.manipulability = np.full(reach.n_ticks, np.nan)
    no_ee.ee_target = np.full((reach.n_ticks, 3), np.nan)
    no_ee.beta = reach.beta.copy()
    no_ee.task_error = reach.task_error.copy()
    no_ee.beta[:, 1] = np.nan
    no_ee.task_error[:, 1] = np.nan
    info = layout.run_info("a", 0, no_ee)
    assert info.signals == ["controller_time"] and info.tasks == ["ee"]
    with_obst = Trace.__new__(Trace)
    with_obst.__dict__.update(reach.__dict__)
    with_obst.min_obstacle_distance = np.full(reach.n_ticks, 0.2)
    assert "obstacle_distance" in layout.run_info("b", 1, with_obst).signals

    def titles(bp) -> list[str]:
        out = []

        def walk(node):
            if isinstance(node, rrb.View):
                out.append(str(node.name))
            for c in getattr(node, "contents", None) or []:
                if not isinstance(c, str):
                    walk(c)

        walk(bp.root_container)
        return out

    alone = titles(layout.blueprint([info]))
    assert not any(t.startswith(("Manipulability", "EE position", "Min. obstacle", "β posture"))
                   for t in alone)
    assert "β ee  —  a" in alone and "Events — a" in alone
    both = titles(layout.blueprint([info, layout.run_info("b", 1, with_obst)]))
    assert "Min. obstacle distance [m]  —  orange: b" in both  # only the run with data
    assert "β posture  —  orange: b" in both
    assert "Events (each row: time, run, event)" in both


def test_a_reflex_is_a_cross_marker_an_error_line_and_the_runs_own_limit(reach, tmp_path):
    """A drives' reflex: a ✕ at its time in both continuity plots, an ERROR line in the events
    table, and the limit line is the run's own (meta["drives"]), absent for drives without a
    torque-rate limit (the iiwa14 profile)."""
    from hqp_bench.model.drives import Reflex

    tr = Trace.__new__(Trace)
    tr.__dict__.update(reach.__dict__)
    rx = Reflex(0.25, "torque_rate", "joint4", 2100.0, 1500.0)
    tr.events = [Event(0.1, "transition_start", "x"), rx.event(),
                 Event(0.2505, "powered_off", "brakes closed after the torque_rate reflex")]
    tr.meta = {**reach.meta, "drives": {"torque_rate": [1500.0] * 7}}
    out = tmp_path / "rx.rrd"
    view.build_recording([("r", tr)], save=out)
    for ent in ("/runs/r/continuity/reflex", "/runs/r/continuity/rate_reflex"):
        t, v = _column(out, ent, "Scalars:scalars")
        assert t.tolist() == [250_000_000], ent
    _, lim = _column(out, "/runs/r/continuity/torque_rate_limit", "Scalars:scalars")
    assert lim == [[1500.0], [1500.0]]
    _, level = _column(out, "/runs/r/events", "TextLog:level")
    assert [x[0] if isinstance(x, list) else x for x in level] == ["INFO", "ERROR", "ERROR"]
    tr.meta = {**reach.meta, "drives": {"torque_rate": None}}
    out2 = tmp_path / "none.rrd"
    view.build_recording([("r", tr)], save=out2)
    temporal, static, _ = _rrd_rows(out2)
    assert "/runs/r/continuity/torque_rate_limit" not in {**temporal, **static}
