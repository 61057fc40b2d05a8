"""The C floor of one 2 kHz tick: what any controller of the arm must at least do per tick,
in one compiled loop with no Python between ticks (``hqp-bench bench``'s ``floor_tick_s``).

A tick of :func:`floor_ticks` is the plant's ``mj_step``, the measured state copied into the
controller's own model data, the model quantities a controller reads (``mj_fwdPosition``:
kinematics, com positions, composite inertia; ``mj_fwdVelocity``: com velocities and the RNE
bias; ``mj_fullM``; the EE site's Jacobian ``mj_jacSite`` and its derivative ``mj_jacDot``),
a Cholesky factorisation of M and the minimum-norm least-squares solution of ``J x = b`` (J the
6 x n site Jacobian, through the Cholesky factor of ``J Jᵀ``): the least a 2 kHz loop of this
arm costs in C, against which the project's own tick is measured.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.dense import _cholesky
from hqp_bench.kernels.mujoco_calls import (_check_columns, _fwd_position, _fwd_velocity, _full_m,
                                            _jac_dot, _jac_site, _ptr, _step)

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def _cholesky_solve(L, b, y):
    """``y`` = the solution of ``L Lᵀ y = b``."""
    n = L.shape[0]
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * y[k]
        y[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = y[i]
        for k in range(i + 1, n):
            v -= L[k, i] * y[k]
        y[i] = v / L[i, i]


@njit(cache=True, _nrt=False)
def floor_ticks(at, plant, model, qpos_plant, qvel_plant, qpos_model, qvel_model, site, body,
                point, M, L, J, Jdot, JJt, LJ, b, y, x, ticks):
    """``ticks`` floor ticks (see the module docstring). ``plant`` and ``model``:
    :func:`hqp_bench.kernels.mujoco_c.handles` of the plant's and the controller's model and
    data (the same arm); ``qpos_*``, ``qvel_*`` their data's state views; ``site`` the EE site,
    ``body`` its body, ``point`` its world position (the site's row of ``site_xpos``); ``M``,
    ``L`` (n x n), ``J``, ``Jdot`` (6 x n), ``JJt``, ``LJ`` (6 x 6), ``b``, ``y`` (6) and ``x``
    (n) the buffers. Returns False if a factorisation met a pivot that is not positive."""
    n = M.shape[0]
    _check_columns(M, model[2])
    _check_columns(J, model[2])
    _check_columns(Jdot, model[2])
    ok = True
    for _ in range(ticks):
        _step(at, (plant[0], plant[1]))
        for i in range(n):
            qpos_model[i] = qpos_plant[i]
            qvel_model[i] = qvel_plant[i]
        _fwd_position(at, (model[0], model[1]))
        _fwd_velocity(at, (model[0], model[1]))
        _full_m(at, (model[0], model[1], _ptr(M)))
        _jac_site(at, (model[0], model[1], _ptr(J), _ptr(J[3:]), np.int32(site)))
        _jac_dot(at, (model[0], model[1], _ptr(Jdot), _ptr(Jdot[3:]), _ptr(point),
                      np.int32(body)))
        ok &= _cholesky(M, L)
        for i in range(6):
            for j in range(6):
                v = 0.0
                for k in range(n):
                    v += J[i, k] * J[j, k]
                JJt[i, j] = v
        ok &= _cholesky(JJt, LJ)
        _cholesky_solve(LJ, b, y)
        for k in range(n):
            v = 0.0
            for i in range(6):
                v += J[i, k] * y[i]
            x[k] = v
    return ok


__all__ = ["floor_ticks"]
