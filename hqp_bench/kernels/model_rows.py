"""The row kernels of the robot model: its update (``mj_fwdPosition``, ``mj_fwdVelocity``,
``M``, ``h``) in one call, the loop's end-effector diagnostics and the manipulability."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.mujoco_calls import (_check_columns, _full_m, _fwd_position, _fwd_velocity,
                                            _jac_site, _mat2quat, _ptr)

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def robot_update(at, hd, q, qd, qpos, qvel, M, h, bias, passive):
    """:meth:`~hqp_bench.model.robot.RobotModel.update` in one call: the measured state into
    the model's data (``qpos``, ``qvel``: its views), ``mj_fwdPosition``, ``mj_fwdVelocity``
    (the RNE without accelerations: ``qfrc_bias``), ``M`` by ``mj_fullM`` and ``h = bias -
    passive`` (eq. 6's C q̇ + g plus the model's passive forces). ``hd``:
    :func:`hqp_bench.kernels.mujoco_c.handles` of that model and data. Returns False, having
    changed nothing, when an entry of ``q`` or ``qd`` is not finite."""
    nv = hd[2]
    if q.shape[0] != nv or qd.shape[0] != nv or qpos.shape[0] != nv or qvel.shape[0] != nv \
            or h.shape[0] != nv or M.shape[0] != nv:
        raise ValueError("robot_update: a vector has not the model's nv entries")
    _check_columns(M, nv)
    for i in range(nv):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return False
    for i in range(nv):
        qpos[i] = q[i]
        qvel[i] = qd[i]
    _fwd_position(at, (hd[0], hd[1]))
    _fwd_velocity(at, (hd[0], hd[1]))
    _full_m(at, (hd[0], hd[1], _ptr(M)))
    for i in range(nv):
        h[i] = bias[i] - passive[i]
    return True


@njit(cache=True, _nrt=False)
def site_diagnostics(at, hd, sid, i, xmat, quat, jac, G):
    """The loop's end-effector diagnostics of tick ``i`` (:func:`hqp_bench.runs.sim.run`):
    the site's orientation as a quaternion into ``quat[i]`` (``mju_mat2Quat`` of ``xmat``, the
    site's row of ``site_xmat``) and, if ``jac`` (6, nv) has rows, its Jacobian (``mj_jacSite``)
    and the manipulability of it, returned (:func:`manipulability`, ``G`` its scratch; NaN
    without rows)."""
    if not 0 <= i < quat.shape[0] or quat.shape[1] != 4 or xmat.shape[0] != 9 \
            or not (jac.shape[0] == 0 or jac.shape[0] == 6) or G.shape[0] < 6 or G.shape[1] < 6:
        raise ValueError("site_diagnostics: i a row of quat (rows of 4), xmat of 9, jac of 0 "
                         "or 6 rows, G at least 6 x 6")
    if jac.shape[0] == 6:
        _check_columns(jac, hd[2])
    _mat2quat(at, (_ptr(quat[i]), _ptr(xmat)))
    if jac.shape[0] == 0:
        return np.nan
    _jac_site(at, (hd[0], hd[1], _ptr(jac[:3]), _ptr(jac[3:]), np.int32(sid)))
    return manipulability(jac, G)


@njit(cache=True, _nrt=False)
def manipulability(J, G):
    """Yoshikawa's index ``sqrt(det(J Jᵀ))`` (the paper's singularity criterion, eq. 20) as the
    product of the diagonal of the Cholesky factor of ``J Jᵀ`` (LAPACK dpotrf's unblocked
    algorithm, as :func:`hqp_bench.limits.singularity.manipulability`); 0 where ``J Jᵀ`` is not
    positive definite (J has lost rank). ``G`` (m, m) is the caller's scratch for the factor."""
    m, n = J.shape
    for i in range(m):
        for j in range(i, m):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            G[i, j] = acc
    w = 1.0
    for j in range(m):  # upper Cholesky, column by column: J Jᵀ = Uᵀ U
        for i in range(j):
            acc = G[i, j]
            for k in range(i):
                acc -= G[k, i] * G[k, j]
            G[i, j] = acc / G[i, i]
        d = G[j, j]
        for k in range(j):
            d -= G[k, j] * G[k, j]
        if d != d:
            return np.nan  # J not finite (as LAPACK's: NaN, not "singular")
        if not d > 0.0:
            return 0.0
        G[j, j] = np.sqrt(d)
        w *= G[j, j]
    return w
