"""The row kernels of the task types: the frame task's pose rows and the joint tasks' rows,
with the trajectories the kernel evaluates itself (hold, quintic, ellipse), from the same
inputs and by the same formula as the tasks' numpy ``rows``: the paper's eqs. 6-7,
``a = a_ref + K_d (v_ref - v) + K_p e``, the rows ``J q̈ = a - J̇q̇``."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.codes import REF_ELLIPSE, REF_HOLD, REF_QUINTIC
from hqp_bench.kernels.mujoco_calls import _check_columns, _jac_dot, _jac_site, _ptr
from hqp_bench.kernels.time_laws import ellipse_phase, quintic_scaling

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


@njit(cache=True, _nrt=False)
def rotation_log(R, out):
    """Rotation vector (axis × angle) of a 3x3 rotation matrix into ``out`` (3,), robust near
    0 and π (:func:`hqp_bench.tasks.frame.rotation_log`, written for the kernel)."""
    _rotation_log9((R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                    R[2, 0], R[2, 1], R[2, 2]), out)


@njit(cache=True, _nrt=False)
def _rotation_log9(R, out):
    """:func:`rotation_log` of the matrix given row-major as a 9-tuple (no array: nothing is
    allocated)."""
    cos = min(max((R[0] + R[4] + R[8] - 1.0) * 0.5, -1.0), 1.0)
    angle = math.acos(cos)
    s0 = R[7] - R[5]
    s1 = R[2] - R[6]
    s2 = R[3] - R[1]
    if angle < 1e-6:
        out[0] = 0.5 * s0
        out[1] = 0.5 * s1
        out[2] = 0.5 * s2
        return
    if math.pi - angle < 1e-4:
        i = 0
        best = R[0]
        for k in range(1, 3):
            if R[4 * k] > best:
                best = R[4 * k]
                i = k
        bii = 0.5 * (R[4 * i] + 1.0)
        d = math.sqrt(max(bii, 1e-12))
        for r in range(3):  # the axis, in out
            out[r] = 0.5 * (R[3 * r + i] + (1.0 if r == i else 0.0)) / d
        if out[0] * s0 + out[1] * s1 + out[2] * s2 < 0.0:
            for r in range(3):
                out[r] = -out[r]
        for r in range(3):
            out[r] = out[r] * angle
        return
    f = angle / (2.0 * math.sin(angle))
    out[0] = s0 * f
    out[1] = s1 * f
    out[2] = s2 * f


# the trajectories' time laws (the functions hqp_bench.trajectory samples with), compiled:
# the same operations, the same values to the bit. time_laws.py is a kernel file, under the
# build key with this one.
_quintic_scaling = njit(cache=True, _nrt=False)(quintic_scaling)
_ellipse_phase = njit(cache=True, _nrt=False)(ellipse_phase)


@njit(cache=True, _nrt=False)
def _norm(e, m):
    """The Euclidean norm of ``e[:m]``."""
    s = 0.0
    for i in range(m):
        s += e[i] * e[i]
    return math.sqrt(s)


@njit(cache=True, _nrt=False)
def _reference(kind, p0, p1, vec, t, ref):
    """A task's trajectory sample (offset, velocity, acceleration) into ``ref`` (3, dim) for
    the kinds the kernel evaluates (``Trajectory.kernel_form``: a hold; a quintic line with
    ``p0`` = t0, ``p1`` = duration, ``vec`` = offset; an ellipse with ``p0`` = t0, ``p1`` =
    ramp, ``vec`` = (a, b, period, u, v)), by the operations of ``hqp_bench.trajectory`` in
    their order; any other ``kind`` leaves ``ref``, which then holds the task's own samples."""
    dim = ref.shape[1]
    if kind == REF_HOLD:
        for r in range(3):
            for i in range(dim):
                ref[r, i] = 0.0
    elif kind == REF_QUINTIC:
        s, sd, sdd = _quintic_scaling(t, p0, p1)
        for i in range(dim):
            ref[0, i] = vec[i] * s
            ref[1, i] = vec[i] * sd
            ref[2, i] = vec[i] * sdd
    elif kind == REF_ELLIPSE:
        tau = t - p0
        s, sd, _ = _quintic_scaling(tau, 0.0, p1)
        th, thd, thdd = _ellipse_phase(tau, p1, vec[2], s, sd)
        c, sn = math.cos(th), math.sin(th)
        a, b = vec[0], vec[1]
        pu, pv = a * (c - 1.0), b * sn  # offset = pu u + pv v
        du, dv = -a * sn, b * c  # d offset / d θ
        eu, ev = -a * c, b * sn  # d² offset / d θ² = eu u - ev v
        for i in range(dim):
            u, v = vec[3 + i], vec[3 + dim + i]
            dp = du * u + dv * v
            ref[0, i] = pu * u + pv * v
            ref[1, i] = dp * thd
            ref[2, i] = (eu * u - ev * v) * thd * thd + dp * thdd


@njit(cache=True, _nrt=False)
def frame_bounds(at, hd, sid, body, A, jd, qd, p, R, R_ref, origin, kind, p0, p1, vec, t, ref,
                 gains, lo, hi, e):
    """The rows of a :class:`~hqp_bench.tasks.frame.FrameTask` (6 rows, or its 3 linear
    rows): ``A`` receives J of site ``sid`` (``mj_jacSite``; world frame, linear then
    angular) and ``jd`` (6, n) J̇ at its position ``p`` on body ``body`` (``mj_jacDot``),
    ``hd`` being the model and data (:func:`hqp_bench.kernels.mujoco_c.handles`); ``p`` and ``R``
    the site's pose; the trajectory (``kind, p0, p1, vec``: :func:`_reference`) gives the
    offset from ``origin``, and ``ref`` receives (p_ref, v_ref, a_ref); ``gains`` = (kp, kd)
    (2, 6); ``e`` (6,) receives the pose error ``[p_ref - p; log(R_ref Rᵀ)]``. Returns the
    norm of the task's error (its first ``m`` entries)."""
    m, n = A.shape
    if not (m == 3 or m == 6) or jd.shape[0] != 6 or p.shape[0] != 3:
        raise ValueError("frame_bounds: A of 3 or 6 rows, jd of 6, p of 3 entries")
    _check_columns(A, hd[2])
    _check_columns(jd, hd[2])
    _jac_site(at, (hd[0], hd[1], _ptr(A), _ptr(A[3:]) if m == 6 else 0, np.int32(sid)))
    _jac_dot(at, (hd[0], hd[1], _ptr(jd), _ptr(jd[3:]), _ptr(p), np.int32(body)))
    _reference(kind, p0, p1, vec, t, ref)
    for i in range(3):
        ref[0, i] = origin[i] + ref[0, i]
        e[i] = ref[0, i] - p[i]
    # R_ref Rᵀ, row-major (a tuple: nothing allocated)
    a, b = R_ref, R
    M = (a[0, 0] * b[0, 0] + a[0, 1] * b[0, 1] + a[0, 2] * b[0, 2],
         a[0, 0] * b[1, 0] + a[0, 1] * b[1, 1] + a[0, 2] * b[1, 2],
         a[0, 0] * b[2, 0] + a[0, 1] * b[2, 1] + a[0, 2] * b[2, 2],
         a[1, 0] * b[0, 0] + a[1, 1] * b[0, 1] + a[1, 2] * b[0, 2],
         a[1, 0] * b[1, 0] + a[1, 1] * b[1, 1] + a[1, 2] * b[1, 2],
         a[1, 0] * b[2, 0] + a[1, 1] * b[2, 1] + a[1, 2] * b[2, 2],
         a[2, 0] * b[0, 0] + a[2, 1] * b[0, 1] + a[2, 2] * b[0, 2],
         a[2, 0] * b[1, 0] + a[2, 1] * b[1, 1] + a[2, 2] * b[1, 2],
         a[2, 0] * b[2, 0] + a[2, 1] * b[2, 1] + a[2, 2] * b[2, 2])
    _rotation_log9(M, e[3:])
    for i in range(m):
        v = 0.0
        jq = 0.0
        for j in range(n):
            v += A[i, j] * qd[j]
            jq += jd[i, j] * qd[j]
        a = gains[0, i] * e[i] - gains[1, i] * v
        if i < 3:
            a += ref[2, i] + gains[1, i] * ref[1, i]
        lo[i] = a - jq
        hi[i] = a - jq
    return _norm(e, m)


@njit(cache=True, _nrt=False)
def joint_bounds(q, qd, joints, origin, kind, p0, p1, vec, t, ref, gains, A, lo, hi, e):
    """The rows of a :class:`~hqp_bench.tasks.posture.JointTask`: ``A`` selects ``joints``
    (J̇ = 0), ``a = acc + kd (vel - q̇_j) + kp (origin + off - q_j)`` with the trajectory's
    (off, vel, acc) (``kind, p0, p1, vec``: :func:`_reference`) in ``ref``; ``gains`` = (kp,
    kd). Returns the norm of the error ``e``."""
    m, n = A.shape
    _reference(kind, p0, p1, vec, t, ref)
    for i in range(m):
        j = joints[i]
        for c in range(n):
            A[i, c] = 0.0
        A[i, j] = 1.0
        e[i] = origin[i] + ref[0, i] - q[j]
        a = ref[2, i] + gains[1, i] * (ref[1, i] - qd[j]) + gains[0, i] * e[i]
        lo[i] = a
        hi[i] = a
    return _norm(e, m)
