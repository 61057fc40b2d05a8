"""The compiled tick's obstacle pair bounds (``hqp_bench.transition.program``'s kernels).

The compiled pair bounds against MuJoCo's distances (never above ``mj_geomDistance``, equal for
capsules and spheres), the compiled pair order and rows against numpy, the close pairs against
the bindings' distances, and other geoms by their bounding spheres. The cascades and the
checked path are in ``test_program.py``, the row assembly in ``test_program_rows.py``.
"""

from __future__ import annotations

import numpy as np

from hqp_bench.kernels import build as core
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build


def _pair_bounds_at_random_states(built, seed: int, count: int):
    """The obstacle source of a built scenario, its model and data, and its pair bounds at
    ``count`` random configurations (a generator, the robot model updated at each)."""
    from hqp_bench.limits.obstacle import ObstacleAvoidance

    robot = built.robot
    src = next(s for s in built.controller.avoidance if isinstance(s, ObstacleAvoidance))
    m, d = robot.model, robot.data
    rng = np.random.default_rng(seed)

    def states():
        for _ in range(count):
            robot.update(rng.uniform(robot.limits.q_min, robot.limits.q_max), np.zeros(robot.n))
            yield src._bounds(m, d)[0]

    return src, m, d, states()


def test_compiled_pair_bounds_never_exceed_mujoco_s_distance():
    """The obstacle rows take MuJoCo's exact distance only where the compiled bound says a pair
    can matter: the bound is never above ``mj_geomDistance`` and, for capsules and spheres,
    equal to it (to 1e-9 m)."""
    import mujoco

    src, m, d, states = _pair_bounds_at_random_states(
        build(load_scenario(scenarios_dir() / "obstacle.yaml")), seed=6, count=40)
    assert src.kernel is not None  # the compiled core's controller hands it over
    fromto = np.zeros(6)
    for bound in states:
        for oi, o in enumerate(src.obstacles):
            for li, g in enumerate(src.links):
                exact = mujoco.mj_geomDistance(m, d, int(g), int(o), 10.0, fromto)
                assert bound[oi, li] <= exact
                assert exact - bound[oi, li] < 1e-6 + 1e-9


def test_compiled_pair_order_and_rows_are_the_numpy_ones():
    """The pairs' order (closest bound first, ties in pair order) and each pair's row
    (eqs. 23-24) of the compiled core against numpy: argsort (stable) and the numpy ``_row``."""
    import mujoco

    RK = core.rows_kernel()
    rng = np.random.default_rng(11)
    nl, no = 5, 3

    def bounds(xpos, out, order):  # close_pairs taking no exact distance: no geom is real
        RK.close_pairs(core.mujoco_at, np.zeros(3, dtype=np.int64), np.arange(nl),
                       np.arange(nl, nl + no), np.full(nl + no, 2, dtype=np.int32), 2, 3, gsize,
                       xpos, np.tile(np.eye(3).ravel(), (nl + no, 1)), np.full(nl + no, 0.1),
                       1e-6, out, order, 0.0, 0.0, 0, np.zeros(nl * no), np.zeros((nl * no, 6)))

    gsize = np.zeros((nl + no, 3))
    gsize[:, 0] = 0.1
    for _ in range(30):  # synthetic spheres, many ties (positions on a coarse grid)
        xpos = rng.integers(-2, 3, size=(nl + no, 3)).astype(float)
        out, order = np.zeros((no, nl)), np.zeros(no * nl, dtype=np.int64)
        bounds(xpos, out, order)
        np.testing.assert_array_equal(order, np.argsort(out.ravel(), kind="stable"))
    # a state that is not finite: the NaN bounds come first (looked at exactly, never skipped)
    xpos[[1, 6]] = np.nan
    bounds(xpos, out, order)
    key = np.where(np.isnan(out.ravel()), -np.inf, out.ravel())
    assert np.isnan(out).sum() == no + nl - 1
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    built = build(load_scenario(scenarios_dir() / "obstacle.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=12, count=20)
    robot = built.robot
    fromto = np.zeros(6)
    for _ in states:
        bound, order = src._bounds(m, d)
        np.testing.assert_array_equal(order, np.argsort(bound.ravel(), kind="stable"))
        qd = rng.normal(0, 1.0, robot.n)
        for g, o, _key in src._pairs[:6]:
            mujoco.mj_geomDistance(m, d, g, o, 10.0, fromto)
            body = int(m.geom_bodyid[g])
            for ft in (fromto, np.concatenate([fromto[:3], fromto[:3]])):  # apart, touching
                J, dd, jq = src._row(robot, body, ft, d.geom_xpos[g], d.geom_xpos[o], qd)
                jac, jacdot = src._jac.copy(), src._jacdot.copy()  # the kernel's mj_jac, mj_jacDot
                src.kernel, kernel = None, src.kernel
                J0, dd0, jq0 = src._row(robot, body, ft, d.geom_xpos[g], d.geom_xpos[o], qd)
                src.kernel = kernel
                np.testing.assert_array_equal(jac, src._jac)
                np.testing.assert_array_equal(jacdot, src._jacdot)
                np.testing.assert_allclose(J, J0, rtol=0, atol=1e-13)
                assert abs(dd - dd0) < 1e-12 and abs(jq - jq0) < 1e-12


def test_compiled_close_pairs_are_the_bindings_distances():
    """The pairs whose exact distance the compiled core takes (``close_pairs``: the bounds, then
    ``mj_geomDistance`` called from the kernel) are those the Python loop takes after the
    compiled bounds, with the same distances and witness points to the bit, over random states
    and reaches (some cutting the loop short, some taking all)."""
    built = build(load_scenario(scenarios_dir() / "obstacle.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=13, count=30)
    rng = np.random.default_rng(14)
    RK = src.kernel
    assert RK is not None
    cut = 0
    for _ in states:
        for distmax, row_reach in ((0.26, 0.205), (rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.3)),
                                   (10.0, 10.0)):
            k, dmin = RK.close_pairs(core.mujoco_at, built.robot.handles, src.links,
                                     src.obstacles, *src._geom_arrays(m, d), 1e-6, src._bound,
                                     src._order, distmax, row_reach, src._bound.size,
                                     src._pair_dist, src._pair_fromto)
            order = src._order.copy()
            dist, ft = src._pair_dist[:k].copy(), src._pair_fromto[:k].copy()
            src._pair_dist[:] = src._pair_fromto[:] = np.nan
            # the Python loop through the bindings, given the same bounds and order
            assert (k, dmin) == src._exact_distances(m, d, src._bound, order, distmax, row_reach)
            assert dmin == (dist.min() if k else np.inf)
            np.testing.assert_array_equal(dist, src._pair_dist[:k])
            np.testing.assert_array_equal(ft, src._pair_fromto[:k])
            cut += k < order.size
    assert 0 < cut < 90  # both ways of ending the loop were seen


def test_pair_bounds_of_other_geoms_are_those_of_their_bounding_spheres():
    """A box obstacle (no exact bound): the bounding-sphere branch, still a lower bound."""
    import mujoco

    from hqp_bench.scenario import parse_scenario

    text = (scenarios_dir() / "obstacle.yaml").read_text().replace(
        "obstacles:\n", "obstacles:\n  - {name: crate, type: box, pos: [-0.5, -0.5, 0.2], "
        "size: [0.05, 0.08, 0.1]}\n", 1)
    src, m, d, states = _pair_bounds_at_random_states(build(parse_scenario(text, "box.yaml")),
                                                      seed=9, count=20)
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "crate")
    oi = src.obstacles.tolist().index(box)
    fromto = np.zeros(6)
    for bound in states:
        for li, g in enumerate(src.links):
            exact = mujoco.mj_geomDistance(m, d, int(g), box, 10.0, fromto)
            sphere = (np.linalg.norm(d.geom_xpos[g] - d.geom_xpos[box]) - m.geom_rbound[g]
                      - m.geom_rbound[box])
            assert bound[oi, li] <= exact
            assert abs(bound[oi, li] - (sphere - 1e-6)) < 1e-12


def test_an_obstacle_other_than_spheres_and_capsules_keeps_its_distances_on_the_bindings():
    """A box (its distance is MuJoCo's convex collision, which allocates from the arena): the
    compiled core takes only the bounds, the exact distances go through the bindings, and the
    rows are those of the source without the compiled core."""
    from hqp_bench.scenario import parse_scenario

    text = (scenarios_dir() / "obstacle.yaml").read_text().replace(
        "obstacles:\n", "obstacles:\n  - {name: crate, type: box, pos: [0.3, -0.2, 0.6], "
        "size: [0.05, 0.08, 0.1]}\n", 1)
    built = build(parse_scenario(text, "box.yaml"))
    src, m, d, states = _pair_bounds_at_random_states(built, seed=10, count=25)
    assert src.kernel is not None and not src._primitive
    seen = 0
    for _ in states:
        rows = src.rows(built.robot, 0.0)
        dmin = src.min_distance
        src.kernel, kernel = None, src.kernel
        try:
            ref = src.rows(built.robot, 0.0)
        finally:
            src.kernel = kernel
        assert [r.key for r in rows] == [r.key for r in ref] and src.min_distance == dmin
        for r, r0 in zip(rows, ref):
            np.testing.assert_allclose(r.J, r0.J, rtol=0, atol=1e-13)
            assert abs(r.lower - r0.lower) < 1e-9 and r.beta == r0.beta
        seen += len(rows)
    assert seen  # some states had rows
