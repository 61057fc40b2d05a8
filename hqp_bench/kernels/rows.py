"""The compiled row assembly of the task types where it pays (numba, nopython).

Each function writes one task's bounds on ``A q̈`` (``J̇q̇`` moved over) into the tick's row
buffer of a :class:`~hqp_bench.transition.program.TickProgram`, from the same inputs and by the same
formula as the task's numpy ``rows`` (the reference the tests compare them with): the paper's
eqs. 6-7, ``a = a_ref + K_d (v_ref - v) + K_p e``, the rows ``J q̈ = a - J̇q̇``.

Imported only through :func:`hqp_bench.kernels.build.load` (which reports numba's absence or a failed
build in one line); the tasks call it through ``hqp_bench.kernels.build.rows_kernel()``.
"""

from __future__ import annotations

import math

import llvmlite.ir as ir
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.codes import REF_ELLIPSE, REF_HOLD, REF_QUINTIC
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


# MuJoCo's C functions the row assembly calls itself, as mujoco.h declares them: name ->
# (return type, parameter types). hqp_bench.kernels.mujoco_c finds them in the library the bindings
# load and checks each declaration against the installed header (core.load fills the address
# table, core.mujoco_at, in this order); the calls below are built from these declarations.
MUJOCO_CALLS = {
    "mj_fwdPosition": ("void", ("const mjModel*", "mjData*")),
    "mj_fwdVelocity": ("void", ("const mjModel*", "mjData*")),
    "mj_fullM": ("void", ("const mjModel*", "const mjData*", "mjtNum*")),
    "mj_jacSite": ("void", ("const mjModel*", "const mjData*", "mjtNum*", "mjtNum*", "int")),
    "mj_jacDot": ("void", ("const mjModel*", "const mjData*", "mjtNum*", "mjtNum*",
                           "const mjtNum[3]", "int")),
    "mju_mat2Quat": ("void", ("mjtNum[4]", "const mjtNum[9]")),
    "mj_jac": ("void", ("const mjModel*", "const mjData*", "mjtNum*", "mjtNum*",
                        "const mjtNum[3]", "int")),
    "mj_geomDistance": ("mjtNum", ("const mjModel*", "mjData*", "int", "int", "mjtNum",
                                   "mjtNum[6]")),
}
_C_SCALARS = {"void": (ir.VoidType(), types.void), "int": (ir.IntType(32), types.int32),
              "mjtNum": (ir.DoubleType(), types.float64)}


def _c_type(decl: str):
    """(LLVM type, numba type) of a C type of :data:`MUJOCO_CALLS`: a pointer (or array) is
    passed as an address (int64)."""
    if decl.endswith("*") or decl.endswith("]"):
        return ir.IntType(8).as_pointer(), types.int64
    return _C_SCALARS[decl]


def _c_arg_ok(given, decl: str) -> bool:
    """Whether a kernel value of numba type ``given`` may be passed for a C parameter of type
    ``decl`` as it is: an address (64-bit integer) for a pointer, an integer of at most 32 bits
    for an ``int``, a float64 for an ``mjtNum``."""
    if decl.endswith("*") or decl.endswith("]"):
        return isinstance(given, types.Integer) and given.bitwidth == 64
    if decl == "int":
        return isinstance(given, types.Integer) and given.bitwidth <= 32
    return given == types.float64


def _mj(name):
    """An intrinsic ``f(at, args)``: MuJoCo's ``name`` (declared in :data:`MUJOCO_CALLS`) called
    at the address ``at[i]``, ``i`` its place there, with the tuple ``args``: an address
    (:func:`_ptr`, or the model and data of :func:`hqp_bench.kernels.mujoco_c.handles`) for each
    pointer, a value for each ``int`` or ``mjtNum`` (cast to it). An address of 0 (the table
    not filled: :func:`hqp_bench.kernels.build.load` fills it) raises instead of calling."""
    slot = list(MUJOCO_CALLS).index(name)
    restype, params = MUJOCO_CALLS[name]
    ll_ret, nb_ret = _c_type(restype)
    lowered = [_c_type(p) for p in params]

    @intrinsic
    def call(typingctx, at, args):
        given = tuple(args)
        if len(given) != len(params) or not all(_c_arg_ok(t, p) for t, p in zip(given, params)):
            raise TypingError(f"{name} takes ({', '.join(params)}), given "
                              f"({', '.join(map(str, given))})")

        def codegen(context, builder, sig, llargs):
            # the address, and its check, as cascade._at takes them: written here
            # again, since numba keys this file's cache on this file alone (code generated by
            # another module's edited function would be served stale)
            table = context.make_array(sig.args[0])(context, builder, llargs[0])
            address = builder.load(cgutils.gep(builder, table.data, slot))
            with cgutils.if_unlikely(builder, cgutils.is_null(builder, address)):
                context.call_conv.return_user_exc(
                    builder, RuntimeError, (f"no address for {name}: the kernel is called "
                                            "through hqp_bench.kernels.build, which fills them",))
            values = []
            for i, (t, (ll, nb)) in enumerate(zip(sig.args[1], lowered)):
                v = context.cast(builder, builder.extract_value(llargs[1], i), t, nb)
                values.append(builder.inttoptr(v, ll) if isinstance(ll, ir.PointerType) else v)
            fnty = ir.FunctionType(ll_ret, [ll for ll, _ in lowered])
            res = builder.call(builder.inttoptr(address, fnty.as_pointer()), values)
            return context.get_dummy_value() if nb_ret is types.void else res

        return nb_ret(at, args), codegen

    return call


@intrinsic
def _ptr(typingctx, a):
    """The address of a C-contiguous float64 array's first element, for a MuJoCo call; any
    other array is a typing error (MuJoCo would read or write it as contiguous)."""
    if not (isinstance(a, types.Array) and a.layout == "C" and a.dtype == types.float64):
        raise TypingError(f"a MuJoCo call takes C-contiguous float64 arrays, given {a}")

    def codegen(context, builder, sig, args):
        data = context.make_array(sig.args[0])(context, builder, args[0]).data
        return builder.ptrtoint(data, ir.IntType(64))

    return types.int64(a), codegen


_fwd_position = _mj("mj_fwdPosition")
_fwd_velocity = _mj("mj_fwdVelocity")
_full_m = _mj("mj_fullM")
_jac_site = _mj("mj_jacSite")
_jac_dot = _mj("mj_jacDot")
_mat2quat = _mj("mju_mat2Quat")
_jac = _mj("mj_jac")
_geom_distance = _mj("mj_geomDistance")


@njit(cache=True, _nrt=False)
def _check_columns(a, nv):
    if a.shape[a.ndim - 1] != nv:
        raise ValueError("a MuJoCo call's buffer has not the model's nv columns")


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


# the trajectories' time laws (the functions hqp_bench.trajectory samples with), compiled:
# the same operations, the same values to the bit. time_laws.py is a kernel file, under the
# build key with this one.
_quintic_scaling = njit(cache=True, _nrt=False)(quintic_scaling)
_ellipse_phase = njit(cache=True, _nrt=False)(ellipse_phase)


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


@njit(cache=True, _nrt=False)
def _norm(e, m):
    """The Euclidean norm of ``e[:m]``."""
    s = 0.0
    for i in range(m):
        s += e[i] * e[i]
    return math.sqrt(s)


@njit(cache=True, _nrt=False)
def _dot3(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True, _nrt=False)
def _segment_distance(p1, q1, p2, q2):
    """Distance between segments p1-q1 and p2-q2 (each a 3-tuple; Ericson, Real-Time
    Collision Detection, 5.1.9), degenerate (point) segments included."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = _dot3(d1x, d1y, d1z, d1x, d1y, d1z)
    e = _dot3(d2x, d2y, d2z, d2x, d2y, d2z)
    f = _dot3(d2x, d2y, d2z, rx, ry, rz)
    eps = 1e-18
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = _dot3(d1x, d1y, d1z, rx, ry, rz)
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = _dot3(d1x, d1y, d1z, d2x, d2y, d2z)
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    wx = rx + s * d1x - t * d2x
    wy = ry + s * d1y - t * d2y
    wz = rz + s * d1z - t * d2z
    return np.sqrt(wx * wx + wy * wy + wz * wz)


@njit(cache=True, _nrt=False)
def _axis_ends(xpos, xmat, g, h):
    """The end points of geom g's local z axis over ±h, as two 3-tuples."""
    ax, ay, az = xmat[g, 2] * h, xmat[g, 5] * h, xmat[g, 8] * h
    x, y, z = xpos[g, 0], xpos[g, 1], xpos[g, 2]
    return (x - ax, y - ay, z - az), (x + ax, y + ay, z + az)


@njit(cache=True, _nrt=False)
def _pair_distance_bounds(links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                         margin, out, order):
    """A lower bound of the distance of every (obstacle, link) geom pair into ``out`` (2-D),
    less ``margin``: exact (the segment distance minus both radii) for spheres and capsules
    (geom types ``sphere`` and ``capsule``; a capsule's axis along its local z, ``xmat``
    row-major, with half-length ``size[1]``), the distance of the bounding spheres for any
    other geom; and into ``order`` the flat pair indices sorted by their bound, closest first
    (stable: ties in pair order, as ``np.argsort(kind="stable")``; a NaN bound first). The
    obstacle rows (eqs. 23-24) take MuJoCo's exact distance only where this bound says a pair
    can matter."""
    nl = links.shape[0]
    for oi in range(obstacles.shape[0]):
        o = obstacles[oi]
        for li in range(nl):
            g = links[li]
            tg, to = gtype[g], gtype[o]
            if (tg == sphere or tg == capsule) and (to == sphere or to == capsule):
                pg, qg = _axis_ends(xpos, xmat, g, gsize[g, 1] if tg == capsule else 0.0)
                po, qo = _axis_ends(xpos, xmat, o, gsize[o, 1] if to == capsule else 0.0)
                b = _segment_distance(pg, qg, po, qo) - gsize[g, 0] - gsize[o, 0]
            else:
                dx = xpos[g, 0] - xpos[o, 0]
                dy = xpos[g, 1] - xpos[o, 1]
                dz = xpos[g, 2] - xpos[o, 2]
                b = np.sqrt(dx * dx + dy * dy + dz * dz) - rbound[g] - rbound[o]
            out[oi, li] = b - margin
    # insertion sort of the pair indices by bound (a few dozen pairs); a NaN bound (a state
    # that is not finite) sorts first, as -inf: such a pair is looked at exactly, never skipped
    for k in range(order.shape[0]):
        v = _sort_key(out[k // nl, k % nl])
        j = k
        while j > 0 and _sort_key(out[order[j - 1] // nl, order[j - 1] % nl]) > v:
            order[j] = order[j - 1]
            j -= 1
        order[j] = k


@njit(cache=True, _nrt=False)
def _sort_key(b):
    return -np.inf if b != b else b


@njit(cache=True, _nrt=False)
def close_pairs(at, hd, links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                margin, bound, order, distmax, row_reach, take, dist, fromto):
    """The pairs an obstacle row can come from, in one call: every pair's lower bound and
    their order (:func:`_pair_distance_bounds`, into ``bound`` and ``order``), then the exact
    distances of those that can matter, at most ``take`` (:func:`_exact_distances`); returns
    how many were taken and the smallest distance among them."""
    _pair_distance_bounds(links, obstacles, gtype, sphere, capsule, gsize, xpos, xmat, rbound,
                          margin, bound, order)
    return _exact_distances(at, hd, links, obstacles, bound, order, distmax, row_reach, take,
                            dist, fromto)


@njit(cache=True, _nrt=False)
def _exact_distances(at, hd, links, obstacles, bound, order, distmax, row_reach, take, dist,
                     fromto):
    """MuJoCo's exact distance (``mj_geomDistance``, up to ``distmax``) and witness points
    (link, obstacle) of the (obstacle, link) pairs in ``order`` (their flat indices, closest
    lower ``bound`` first: :func:`_pair_distance_bounds`), into ``dist[k]`` and ``fromto[k]``,
    until the next bound is at least ``distmax``, or beyond both the smallest distance so far
    and ``row_reach`` (the pairs left can change neither the minimum nor the rows), or
    ``take`` pairs were taken. Returns how many were, and the smallest of their distances
    (inf for none; a NaN distance is no minimum)."""
    nl = links.shape[0]
    if fromto.shape[1] != 6 or dist.shape[0] < order.shape[0] \
            or fromto.shape[0] < order.shape[0]:
        raise ValueError("close_pairs: a row of dist and of fromto (6) per pair")
    dmin = np.inf
    k = 0
    for idx in order:
        if k >= take:
            break
        lb = bound[idx // nl, idx % nl]
        if lb >= distmax or (lb > dmin and lb > row_reach):
            break
        d = _geom_distance(at, (hd[0], hd[1], np.int32(links[idx % nl]),
                                np.int32(obstacles[idx // nl]), distmax, _ptr(fromto[k])))
        dist[k] = d
        if d < dmin:
            dmin = d
        k += 1
    return k, dmin


@njit(cache=True, _nrt=False)
def pair_row(at, hd, body, fromto, x_link, x_obs, jac, jacdot, qd, J):
    """One obstacle row (eqs. 23-24) from the pair's witness points ``fromto`` (link, obstacle):
    the translational Jacobian ``jac`` of the link's point (fixed in link body ``body``) and
    its derivative ``jacdot`` (``mj_jac``, ``mj_jacDot``; ``hd``: the model and data), then
    ``J = u_cᵀ J_i`` into ``J``; returns ``(ḋ, u_cᵀ J̇_i q̇)``. ``u_c`` is the unit vector from
    the obstacle's point to the link's; for touching or penetrating geoms (witness points
    closer than 1e-9 m) the line between the geoms' centres ``x_obs`` → ``x_link`` instead."""
    if fromto.shape[0] != 6 or jac.shape[0] != 3 or jacdot.shape[0] != 3:
        raise ValueError("pair_row: fromto of 6 entries, jac and jacdot of 3 rows")
    _check_columns(jac, hd[2])
    _check_columns(jacdot, hd[2])
    _jac(at, (hd[0], hd[1], _ptr(jac), 0, _ptr(fromto), np.int32(body)))
    _jac_dot(at, (hd[0], hd[1], _ptr(jacdot), 0, _ptr(fromto), np.int32(body)))
    dx, dy, dz = fromto[0] - fromto[3], fromto[1] - fromto[4], fromto[2] - fromto[5]
    norm = math.sqrt(_dot3(dx, dy, dz, dx, dy, dz))
    if norm < 1e-9:
        dx, dy, dz = x_link[0] - x_obs[0], x_link[1] - x_obs[1], x_link[2] - x_obs[2]
        norm = math.sqrt(_dot3(dx, dy, dz, dx, dy, dz))
        if norm == 0.0:
            norm = 1.0
    ux, uy, uz = dx / norm, dy / norm, dz / norm
    dd = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    for j in range(J.shape[0]):
        J[j] = ux * jac[0, j] + uy * jac[1, j] + uz * jac[2, j]
        dd += J[j] * qd[j]
        ax += jacdot[0, j] * qd[j]
        ay += jacdot[1, j] * qd[j]
        az += jacdot[2, j] * qd[j]
    return dd, _dot3(ux, uy, uz, ax, ay, az)


@njit(cache=True, _nrt=False)
def joint_depths(q, lo_edge, hi_edge, buffer, u):
    """How far each joint is into its nearer buffer, in buffers, into ``u``
    (:meth:`hqp_bench.limits.joint_limit.JointLimitAvoidance.depth`: the same operations, and
    Python's ``max``, which keeps the first of equals); returns the largest (-inf for none)."""
    if lo_edge.shape[0] != q.shape[0] or hi_edge.shape[0] != q.shape[0] \
            or u.shape[0] != q.shape[0]:
        raise ValueError("joint_depths: an edge of each side and a depth per joint")
    largest = -np.inf
    for i in range(q.shape[0]):
        below = (lo_edge[i] - q[i]) / buffer
        above = (q[i] - hi_edge[i]) / buffer
        d = above if above > below else below
        u[i] = d
        if i == 0 or d > largest:
            largest = d
    return largest


@njit(cache=True, _nrt=False)
def complete_q(J, perm, Q_prev, Q, W):
    """The complete orthogonal factor Q (m, m) of ``J[:, perm] = Q R`` (m <= n) by Householder
    reflections, LAPACK's (dgeqr2 / dlarfg: ``R[j, j] = -sign(α) ‖x‖``; dorg2r), so Q is
    LAPACK's up to rounding; each column's sign then flipped where its dot product with
    ``Q_prev``'s is negative, if ``Q_prev`` has m rows (eq. 21's basis, continued from the last
    tick: :mod:`hqp_bench.limits.singularity`). ``W`` (m, n + 1): scratch."""
    m = J.shape[0]
    n = perm.shape[0]
    k = min(m, n)
    for i in range(m):
        for j in range(n):
            W[i, j] = J[i, perm[j]]
    taus = W[:, n]  # the reflectors' τ (k <= m of them)
    for j in range(k):
        alpha = W[j, j]
        xn = 0.0
        for i in range(j + 1, m):
            xn += W[i, j] * W[i, j]
        if xn == 0.0:
            taus[j] = 0.0
            continue
        beta = -math.copysign(math.sqrt(alpha * alpha + xn), alpha)
        taus[j] = (beta - alpha) / beta
        scale = 1.0 / (alpha - beta)
        for i in range(j + 1, m):
            W[i, j] *= scale
        W[j, j] = beta
        for c in range(j + 1, n):  # H_j = I - τ v vᵀ (v = (1, W[j+1:, j])) on the rest
            d = W[j, c]
            for i in range(j + 1, m):
                d += W[i, j] * W[i, c]
            d *= taus[j]
            W[j, c] -= d
            for i in range(j + 1, m):
                W[i, c] -= d * W[i, j]
    for i in range(m):  # Q = H_0 ... H_{k-1} applied to the identity, last reflector first
        for c in range(m):
            Q[i, c] = 1.0 if i == c else 0.0
    for j in range(k - 1, -1, -1):
        t = taus[j]
        if t == 0.0:
            continue
        for c in range(j, m):
            d = Q[j, c]
            for i in range(j + 1, m):
                d += W[i, j] * Q[i, c]
            d *= t
            Q[j, c] -= d
            for i in range(j + 1, m):
                Q[i, c] -= d * W[i, j]
    if Q_prev.shape[0] == m:
        for c in range(m):
            d = 0.0
            for i in range(m):
                d += Q[i, c] * Q_prev[i, c]
            if d < 0.0:
                for i in range(m):
                    Q[i, c] = -Q[i, c]


@njit(cache=True, _nrt=False)
def split_rows(Q, J, lower, jdqd, A, lo, hi):
    """A split task's rows (eqs. 21-22): ``A = Qᵀ J``, ``lo = hi = Qᵀ (lower - J̇q̇)`` (an
    equality task's bound, J̇q̇ moved over)."""
    m, n = J.shape
    for r in range(m):
        b = 0.0
        for i in range(m):
            b += Q[i, r] * (lower[i] - jdqd[i])
        lo[r] = b
        hi[r] = b
        for c in range(n):
            a = 0.0
            for i in range(m):
                a += Q[i, r] * J[i, c]
            A[r, c] = a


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
