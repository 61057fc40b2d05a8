"""MuJoCo's C functions called from the compiled core (hqp_bench.kernels.mujoco_c): the declarations
are checked against the installed header, a MuJoCo that differs is refused in one line, and each
compiled call gives what the same function gives through the bindings, to the bit."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels import build as core
from hqp_bench.kernels import codes, mujoco_c
from hqp_bench.resources import scenarios_dir
from hqp_bench.scenario import load_scenario
from hqp_bench.scenario.build import build


@pytest.fixture(scope="module")
def RK():
    return core.rows_kernel()


def test_declarations_are_read_as_the_header_writes_them():
    header = """
    // a comment naming MJAPI void mj_fake(int x);
    MJAPI void mj_a(const mjModel* m, mjData *d);
    MJAPI mjtNum   mj_b(const mjModel * m, mjData* d, int geom1,
                        int geom2, mjtNum distmax, mjtNum fromto[6]);
    /* MJAPI void mj_c(int gone); */
    MJAPI void mj_c(const mjtNum point[ 3 ], int);
    MJAPI const char* mj_d(void);
    """
    got = mujoco_c.declarations(header, ["mj_a", "mj_b", "mj_c", "mj_d", "mj_fake"])
    assert got == {
        "mj_a": ("void", ("const mjModel*", "mjData*")),
        "mj_b": ("mjtNum", ("const mjModel*", "mjData*", "int", "int", "mjtNum", "mjtNum[6]")),
        "mj_c": ("void", ("const mjtNum[3]", "int")),
        "mj_d": ("const char*", ()),
    }


def test_the_kernel_s_declarations_are_the_installed_header_s(RK):
    declared = mujoco_c.declarations(mujoco_c.header_path().read_text(), RK.MUJOCO_CALLS)
    assert declared == RK.MUJOCO_CALLS
    table = mujoco_c.addresses(RK.MUJOCO_CALLS)
    assert table.all() and len(set(table.tolist())) == len(table)
    np.testing.assert_array_equal(core.mujoco_at[:len(table)], table)


def test_a_mujoco_whose_declaration_differs_is_refused_naming_it(RK):
    calls = dict(RK.MUJOCO_CALLS)
    calls["mj_fullM"] = ("void", ("const mjModel*", "mjtNum*", "const mjtNum*"))  # MuJoCo 3's
    with pytest.raises(RuntimeError, match=r"declares mj_fullM as void mj_fullM\(const mjModel\*, "
                                           r"const mjData\*, mjtNum\*\), the compiled core calls "
                                           r"void mj_fullM\(const mjModel\*, mjtNum\*"):
        mujoco_c.addresses(calls)
    with pytest.raises(RuntimeError, match="does not declare mj_gone"):
        mujoco_c.addresses({"mj_gone": ("void", ())})


def test_without_mujoco_s_c_library_the_core_says_why_and_the_reference_runs():
    """A fresh interpreter whose MuJoCo has no C library to be found: the compiled core fails in
    one line naming it; the reference core still runs a scenario's controller."""
    code = (
        "from hqp_bench.kernels import mujoco_c\n"
        "def missing():\n"
        "    raise FileNotFoundError('MuJoCo C library is not in /nowhere')\n"
        "mujoco_c.library_path = missing\n"
        "from hqp_bench.kernels.build import CoreUnavailable, load\n"
        "try:\n"
        "    load()\n"
        "except CoreUnavailable as e:\n"
        "    print('ERR', e)\n"
        "from hqp_bench.runs.runner import run_scenario\n"
        "r = run_scenario('swap3', ['controller.core=reference', 'duration=0.05'], quiet=True,\n"
        "                 record=False)\n"
        "print('REF', r.trace.n_ticks, r.trace.error)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    err = [ln for ln in lines if ln.startswith("ERR")]
    assert len(err) == 1 and "MuJoCo C library is not in /nowhere" in err[0], lines
    assert "core='reference'" in err[0]
    assert lines[-1] == "REF 100 ", lines


def _robot_at(seed: int) -> tuple[RobotModel, np.ndarray, np.ndarray]:
    robot = RobotModel.from_xml()
    rng = np.random.default_rng(seed)
    return (robot, rng.uniform(robot.limits.q_min, robot.limits.q_max),
            rng.normal(0.0, 1.5, robot.n))


def test_the_compiled_model_update_is_the_bindings_to_the_bit(RK):
    compiled, reference = RobotModel.from_xml(), RobotModel.from_xml()
    compiled.use_compiled(RK)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(compiled.limits.q_min, compiled.limits.q_max)
        qd = rng.normal(0.0, 2.0, compiled.n)
        compiled.update(q, qd)
        reference.update(q, qd)
        for name in ("M", "h", "q", "qd"):
            np.testing.assert_array_equal(getattr(compiled, name), getattr(reference, name))
        for field in ("xpos", "xmat", "site_xpos", "cdof_dot", "qfrc_bias", "cvel"):
            np.testing.assert_array_equal(getattr(compiled.data, field),
                                          getattr(reference.data, field))


def test_the_compiled_frame_rows_take_the_bindings_jacobians(RK):
    """``frame_bounds`` takes J (6 rows, or 3 for a position-only task: the rows after them are
    not touched) and J̇ itself: those of mj_jacSite and mj_jacDot to the bit."""
    robot, q, qd = _robot_at(4)
    robot.update(q, qd)
    m, d = robot.model, robot.data
    sid = robot.site_id("ee")
    body = int(m.site_bodyid[sid])
    p, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
    want_J, want_jd = np.zeros((6, robot.n)), np.zeros((6, robot.n))
    mujoco.mj_jacSite(m, d, want_J[:3], want_J[3:], sid)
    mujoco.mj_jacDot(m, d, want_jd[:3], want_jd[3:], p, body)
    for rows in (6, 3):
        buf = np.full((8, robot.n), 7.0)  # a row buffer: the task's rows, then another's
        jd = np.zeros((6, robot.n))
        lo, hi, e = np.zeros(rows), np.zeros(rows), np.zeros(6)
        RK.frame_bounds(core.mujoco_at, robot.handles, sid, body, buf[:rows], jd, qd, p, R,
                        np.eye(3), p.copy(), codes.REF_HOLD, 0.0, 0.0, np.zeros(1), 0.0,
                        np.zeros((3, 3)), np.ones((2, 6)), lo, hi, e)
        np.testing.assert_array_equal(buf[:rows], want_J[:rows])
        assert (buf[rows:] == 7.0).all()
        np.testing.assert_array_equal(jd, want_jd)


def test_the_compiled_site_diagnostics_are_the_bindings(RK):
    from hqp_bench.limits.singularity import manipulability

    robot, q, qd = _robot_at(5)
    robot.update(q, qd)
    m, d = robot.model, robot.data
    sid = robot.site_id("ee")
    quat = np.zeros((3, 4))
    jac, G = np.zeros((6, robot.n)), np.zeros((6, 6))
    w = RK.site_diagnostics(core.mujoco_at, robot.handles, sid, 1, d.site_xmat[sid], quat, jac, G)
    want_q, want_J = np.zeros(4), np.zeros((6, robot.n))
    mujoco.mju_mat2Quat(want_q, d.site_xmat[sid])
    mujoco.mj_jacSite(m, d, want_J[:3], want_J[3:], sid)
    np.testing.assert_array_equal(quat[1], want_q)
    assert not quat[[0, 2]].any()
    np.testing.assert_array_equal(jac, want_J)
    assert w == manipulability(want_J, RK)
    no_rows = np.zeros((0, robot.n))
    assert np.isnan(RK.site_diagnostics(core.mujoco_at, robot.handles, sid, 2, d.site_xmat[sid],
                                        quat, no_rows, G))
    np.testing.assert_array_equal(quat[2], want_q)


def test_buffers_mujoco_would_misread_are_refused(RK):
    """A buffer that is not C-contiguous is a typing error (MuJoCo reads and writes it as
    contiguous); one whose columns are not the model's joints a ValueError; nothing written."""
    from numba.core.errors import TypingError

    robot, q, qd = _robot_at(6)
    robot.update(q, qd)
    d = robot.data
    sid = robot.site_id("ee")
    G = np.zeros((6, 6))
    strided = np.zeros((6, 2 * robot.n))[:, ::2]
    with pytest.raises(TypingError, match="C-contiguous float64"):
        RK.site_diagnostics(core.mujoco_at, robot.handles, sid, 0, d.site_xmat[sid],
                            np.zeros((1, 4)), strided, G)
    wide, quat = np.zeros((6, robot.n + 1)), np.zeros((1, 4))
    with pytest.raises(ValueError, match="nv columns"):
        RK.site_diagnostics(core.mujoco_at, robot.handles, sid, 0, d.site_xmat[sid], quat, wide,
                            G)
    assert not wide.any() and not quat.any()
    rows = np.zeros((3, 4))
    for i, g in ((1, G), (-1, G), (0, np.zeros((5, 5)))):  # past the rows given; G too small
        with pytest.raises(ValueError, match="site_diagnostics"):
            RK.site_diagnostics(core.mujoco_at, robot.handles, sid, i, d.site_xmat[sid],
                                rows[:1], np.zeros((6, robot.n)), g)
    assert not rows.any()


def test_a_c_call_refuses_a_value_of_another_kind():
    """A float where MuJoCo takes a pointer, or a 64-bit integer for an ``int``, is a typing
    error of the kernel function, not a call."""
    from numba import njit
    from numba.core.errors import TypingError

    RK = core.rows_kernel()

    @njit
    def float_for_pointer(at, x):
        RK.mujoco_calls._mat2quat(at, (x, x))

    @njit
    def wide_int(at, hd, a, b):
        RK.mujoco_calls._jac_site(at, (hd[0], hd[1], a, b, hd[2]))

    with pytest.raises(TypingError, match="mju_mat2Quat takes"):
        float_for_pointer(core.mujoco_at, 1.0)
    with pytest.raises(TypingError, match="mj_jacSite takes"):
        wide_int(core.mujoco_at, np.zeros(3, dtype=np.int64), 0, 0)


def test_a_model_whose_arena_could_run_out_updates_through_the_bindings(RK):
    """MuJoCo's error inside a kernel call would end the process: a model whose worst-case
    update uses more than half of its arena (``<size memory="1K"/>``) is kept on the bindings,
    where running out is a FatalError; with 2K it is compiled."""
    xml = """<mujoco><size memory="{}"/><worldbody>
    <body><joint name="a" axis="0 0 1" range="-1 1"/><geom type="capsule" size="0.05 0.1"/>
    <body pos="0 0 0.5"><joint name="b" axis="0 1 0" range="-1 1"/>
    <geom type="capsule" size="0.05 0.1"/></body></body></worldbody>
    <actuator><motor joint="a" ctrlrange="-1 1"/><motor joint="b" ctrlrange="-1 1"/></actuator>
    </mujoco>"""
    for memory, compiled in (("1K", False), ("2K", True)):
        robot = RobotModel(mujoco.MjModel.from_xml_string(xml.format(memory)))
        robot.use_compiled(RK)
        assert (robot.kernel is not None) == compiled, memory
    assert RobotModel.from_xml().arena_ample()


def test_a_copied_robot_model_calls_its_own_data(RK):
    import pickle

    robot, q, qd = _robot_at(8)
    robot.use_compiled(RK)
    robot.update(q, qd)
    copy = pickle.loads(pickle.dumps(robot))
    assert copy.handles[1] == copy.data._address != robot.data._address
    copy.update(q + 0.1, qd)
    np.testing.assert_array_equal(copy.data.qpos, q + 0.1)
    np.testing.assert_array_equal(robot.data.qpos, q)  # the original's data untouched


def test_a_controller_s_robot_model_updates_through_the_compiled_core():
    """...and through the bindings again under a controller of the reference core."""
    from hqp_bench.control.controller import Controller
    from hqp_bench.tasks import PostureTask

    built = build(load_scenario(scenarios_dir() / "swap3.yaml"))
    robot = built.controller.robot
    assert robot.kernel is core.rows_kernel()
    Controller(robot, [PostureTask("posture", kp=10.0)], ["posture"], core="reference")
    assert robot.kernel is None
    reference = build(load_scenario(scenarios_dir() / "swap3.yaml", ["controller.core=reference"]))
    assert reference.controller.robot.kernel is None


@pytest.mark.parametrize("compiled", [True, False])
def test_a_state_that_is_not_finite_changes_nothing(RK, compiled):
    robot, q, qd = _robot_at(7)
    if compiled:
        robot.use_compiled(RK)
    assert robot.update(q, qd) is True
    before = (robot.q.copy(), robot.M.copy(), robot.h.copy(), robot.data.xpos.copy())
    for bad in (np.nan, np.inf, -np.inf):
        for which in (0, 1):
            state = [q.copy(), qd.copy()]
            state[which][3] = bad
            assert robot.update(*state) is False
            np.testing.assert_array_equal(robot.q, before[0])
            np.testing.assert_array_equal(robot.M, before[1])
            np.testing.assert_array_equal(robot.h, before[2])
            np.testing.assert_array_equal(robot.data.xpos, before[3])
            np.testing.assert_array_equal(robot.data.qpos, q)
