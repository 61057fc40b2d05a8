"""The C floor of a tick (``hqp_bench.kernels.floor``): it steps the plant and computes what a
controller needs, the same as MuJoCo's Python calls and numpy give for that state."""

from __future__ import annotations

import mujoco
import numpy as np

from hqp_bench.kernels import build
from hqp_bench.kernels.mujoco_c import handles
from hqp_bench.resources import models_dir


def test_floor_ticks_step_the_plant_and_compute_the_model_quantities():
    F = build.floor_kernel()
    path = str(models_dir() / "panda.xml")
    pm, m = mujoco.MjModel.from_xml_path(path), mujoco.MjModel.from_xml_path(path)
    pd, d = mujoco.MjData(pm), mujoco.MjData(m)
    pd.qpos[:] = np.linspace(-0.5, 0.5, pm.nq)
    pd.qvel[:] = 0.3
    mujoco.mj_forward(pm, pd)
    pd.ctrl[:] = pd.qfrc_bias[:pm.nu] * 0.5
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    n = m.nv
    M, L, J, Jd = np.zeros((n, n)), np.zeros((n, n)), np.zeros((6, n)), np.zeros((6, n))
    JJt, LJ, b, y, x = np.zeros((6, 6)), np.zeros((6, 6)), np.arange(1.0, 7.0), np.zeros(6), np.zeros(n)
    t0 = pd.time
    ok = F.floor_ticks(build.mujoco_at, handles(pm, pd), handles(m, d), pd.qpos, pd.qvel, d.qpos,
                       d.qvel, sid, int(m.site_bodyid[sid]), d.site_xpos[sid], M, L, J, Jd, JJt,
                       LJ, b, y, x, 3)
    assert ok
    assert np.isclose(pd.time - t0, 3 * pm.opt.timestep)  # three plant steps
    np.testing.assert_array_equal(d.qpos, pd.qpos)  # the model holds the plant's last state
    # what MuJoCo's Python calls give at that state
    ref = mujoco.MjData(m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel
    mujoco.mj_fwdPosition(m, ref)
    mujoco.mj_fwdVelocity(m, ref)
    Mref = np.zeros((n, n))
    mujoco.mj_fullM(m, ref, Mref)
    np.testing.assert_allclose(M, Mref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(L @ L.T, M, rtol=1e-10, atol=1e-12)
    Jref = np.zeros((6, n))
    mujoco.mj_jacSite(m, ref, Jref[:3], Jref[3:], sid)
    np.testing.assert_allclose(J, Jref, atol=1e-12)
    np.testing.assert_allclose(x, np.linalg.pinv(Jref) @ b, rtol=1e-8, atol=1e-10)
