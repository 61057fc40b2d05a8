"""The compiled cascade kernel (numba, nopython): the strict HQP cascade of :mod:`hqp_bench.qp.hqp`
written over preallocated buffers, one call (:func:`run_program`) per tick; it allocates nothing.

This module is imported only through :mod:`hqp_bench.kernels.build`, which handles numba's absence or a
failed build. It implements, level by level, exactly the algorithm of
:meth:`hqp_bench.qp.hqp.HierarchicalQP.begin` / ``push`` / ``finish`` (the *reference* core):

* hard equality rows pinned (``x = x_p + Z y``, eq. 5), hard inequality rows inherited;
* an equality level in closed form (minimum-norm least squares of ``A Z y = b - A x_p``),
  accepted when it satisfies the inherited inequality rows;
* an inequality-only level already satisfied at the current optimum merely inherited;
* otherwise the level QP over ``(y, slacks)`` by the exact primal active-set step (KKT-checked),
  the rows with a non-zero slack or a non-zero multiplier pinned, the satisfied ones inherited;
* blended bounds (eq. 11/17, ``β l + (1-β) A x_ref``) computed here from the offset cascade's
  solution, but only for a level that still has freedom (an offset never needed is never asked
  for);
* the minimum-norm finish.

The rank of every ``A Z`` is decided by an SVD (``σ > rank_tol max(1, σ_max)``), the test the
reference applies whenever its pivoted QR cannot prove full rank; both give the same solution
up to rounding. The SVD is a one-sided Jacobi SVD for any number of columns (LAPACK's, through
``numpy.linalg.svd``, would allocate its work arrays on every call). What the active-set step
cannot settle is reported (``UNSETTLED``) and the caller solves that cascade with the reference
core, whose QP backend (proxsuite, quadprog) decides it.

State of a cascade after ``j`` levels is snapshot ``j`` of its slot ``k``: ``x``, ``x_p``,
``Z[:, :p]``, and the inherited rows ``C[:mc]`` (rows only ever append, so a snapshot of the
rows is a count). A cascade that shares a prefix with one solved before starts from that one's
snapshot (copied), a cascade that needs an offset solution stops at that level (status
``NEED_REF``) and resumes from its own snapshot once the offset is known.

**No allocation.** Every temporary lives in two scratch arenas the Python side owns
(:class:`hqp_bench.kernels.workspace.Workspace`): ``S`` (float64) and ``SI`` (int64; the kernel's
flags are 0/1 in it). A function carves its temporaries from the front of the arena it is
given, ``_mat(S, w, m, n)`` (``S[w:w + m n]`` as an (m, n) view, after checking that ``S``
reaches that far) or ``_vec(S, w, k)``, and hands the rest, ``_rest(S, used)``, to its callees:
a stack discipline, so the arenas
are free again when a function returns (a level's temporaries live only while the level is
solved; the state that lasts is in the snapshot buffers). What a caller needs filled it passes
in (``out`` arguments); what a factorisation produces goes into buffers of its largest size with
the rank returned. A carve that would not fit raises :class:`~hqp_bench.kernels.workspace.ArenaFull`
before anything is written out of bounds; :meth:`~hqp_bench.kernels.workspace.Workspace.call` grows the
arenas and runs the call again (a call is repeatable: it reads only its inputs and the
snapshots it started from, and writes its results afresh). Buffers that ``np.zeros`` /
``np.eye`` gave before are zeroed explicitly and every sum is formed in the same order, so the
answers are the same to the bit.

With nothing to allocate the kernel needs no reference counting either: every function is
compiled with ``_nrt=False`` (numba's runtime off for that function; nothing process-wide).
That makes an allocation a compile error rather than a slow path, removes the per-view
reference counts (a swap3 transition tick's call 10.4 → 6.3 µs) and the records numba would
otherwise make for each array argument, so a call's NRT allocation count is exactly zero
(``tests/test_kernel_alloc.py``). Such a function cannot return a view of an argument, which
is why a carve is a numba intrinsic (inlined where it is used) rather than a function.

**Few layers.** numba links each function's callees into the function's own compiled module
and optimises and emits the whole again, so every layer of calls pays again for all the code
below it. The kernel therefore has one entry, :func:`run_program`, that holds the whole cascade
(the hard rows, the level loop, the finish); :class:`~hqp_bench.kernels.workspace.Workspace` runs a
single cascade as a one-cascade program of it. It calls its three heavy helpers (the level QP,
the null-space update, the minimum-norm factors) by address (:func:`_at`), as the null-space
update calls the factors, so that their code is built once, in their own libraries; on a first
build the level QP and the factors are built in another process than :func:`run_program`.
(:func:`hqp_bench.kernels.build._build_options` also has LLVM optimise the other helpers lightly on
their own, since only their caller's optimisation of them is ever run.)
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

# Declared argument types for the helpers called from several places: one compiled
# specialisation each (numba would otherwise compile one per layout, 'C' or a strided view,
# and one per literal constant argument). 'A' layout accepts every array the kernel passes;
# the arenas are 1-D contiguous ('C'), so that the views carved from them reshape.
_V = types.float64[:]
_M = types.float64[:, :]
_IV = types.int64[:]
_S = types.float64[::1]
_SI = types.int64[::1]
# the same, C-contiguous, for the routines that only ever see whole buffers (carved from the
# arenas or snapshot slices): their inner loops then index without strides, as the
# specialisations numba made when they took freshly allocated arrays
_VC = types.float64[::1]
_MC = types.float64[:, ::1]
_IC = types.int64[::1]
_I = types.int64
_F = types.float64
_B = types.boolean

# The status codes and the meta columns live in hqp_bench.kernels.codes; numba freezes them
# into the compiled code (codes.py is a kernel file: a change there rebuilds the kernels).
from hqp_bench.kernels.build import require_keyed_cache  # noqa: E402
from hqp_bench.kernels.codes import (  # noqa: E402
    BAD_ROWS, INFEASIBLE, META_FIRST_LEVEL, META_FIRST_REF, META_FIRST_RMAP, META_FIRST_ROW,
    META_FIRST_TO_SOLVE, META_HARD_ROWS, META_HARD_START, META_LEVELS, META_REFS, META_ROWS,
    META_SLOT, META_START_LEVEL, META_START_SLOT, META_WEIGHT_SLOT, NEED_REF, NON_FINITE,
    NUMERICAL, PRM_BAND, PRM_BLEND_DAMPING, PRM_DAMPING, PRM_FEAS_TOL, PRM_RANK_TOL,
    PRM_RELAX_TOL, SOLVED, UNSETTLED)
from hqp_bench.kernels.workspace import ArenaFull  # noqa: E402

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

_BIG = 1e20
_POLISH_ITER = 25  # active-set steps of _polish (HierarchicalQP._polish's max_iter)

SIGNATURES: dict[str, tuple] = {}  # each declared helper's argument types, in this file's order


CALLED_AT: dict[str, types.Type] = {}  # the helpers called by address (_at): their return types


def _declared(*argtypes):
    """A helper with one declared specialisation (``argtypes``), compiled (or loaded from the
    cache) by :func:`hqp_bench.kernels.build.load` in this file's order rather than at import, so
    that two processes can share a first build; the load checks that each ends with exactly
    that one specialisation."""
    def wrap(f):
        SIGNATURES[f.__name__] = argtypes
        return njit(cache=True, _nrt=False)(f)
    return wrap


def _called_at(restype, *argtypes):
    """A declared helper (:func:`_declared`) that :func:`run_program` calls by address
    (:func:`_at`), with its return type declared too: compiled to exactly
    ``restype(*argtypes)``, so that a caller's build needs neither its code nor its types."""
    def wrap(f):
        CALLED_AT[f.__name__] = restype
        return _declared(*argtypes)(f)
    return wrap


# ------------------------------------------------------------------ scratch and small loops
def _view(context, builder, arena_type, arena, start, shape, view_type):
    """The code of a carve: a C-contiguous view of ``shape`` at element ``start`` of the arena,
    after checking that the arena reaches that far (else ArenaFull, raised as numba raises).
    The sizes are never negative (the kernel's dimensions; :func:`_rest` checks its start)."""
    src = make_array(arena_type)(context, builder, arena)
    size = shape[0]
    for d in shape[1:]:
        size = builder.mul(size, d)
    end = builder.add(start, size)
    length = builder.extract_value(src.shape, 0)
    past = builder.or_(builder.icmp_signed(">", end, length),
                       builder.icmp_signed(">", start, length))
    with cgutils.if_unlikely(builder, past):
        context.call_conv.return_user_exc(builder, ArenaFull,
                                          ("the kernel's scratch is too small for this call",))
    itemsize = context.get_constant(
        types.intp, context.get_abi_sizeof(context.get_data_type(arena_type.dtype)))
    strides = [itemsize]
    for d in reversed(shape[1:]):
        strides.insert(0, builder.mul(strides[0], d))
    view = make_array(view_type)(context, builder)
    populate_array(view, data=builder.gep(src.data, [start]), shape=shape, strides=strides,
                   itemsize=itemsize, meminfo=src.meminfo)
    return view._getvalue()


def _intp_args(context, builder, sig, args):
    return [context.cast(builder, v, t, types.intp) for v, t in zip(args[1:], sig.args[1:])]


@intrinsic
def _mat(typingctx, S, w, m, n):
    """``S[w:w + m n].reshape((m, n))``, a carve from an arena (float or int), or ArenaFull
    when the arena is shorter. Written as numba intrinsic so that a carve is a few
    instructions: numba's own slice and reshape bring their general checks and error paths
    into every one of the kernel's ~100 carves, which LLVM then optimises in every caller."""
    view_type = types.Array(S.dtype, 2, "C")

    def codegen(context, builder, sig, args):
        w_, m_, n_ = _intp_args(context, builder, sig, args)
        return _view(context, builder, sig.args[0], args[0], w_, [m_, n_], view_type)

    return view_type(S, w, m, n), codegen


@intrinsic
def _vec(typingctx, S, w, k):
    """``S[w:w + k]``, a carve from an arena (float or int), or ArenaFull when the arena is
    shorter (see :func:`_mat`)."""
    view_type = types.Array(S.dtype, 1, "C")

    def codegen(context, builder, sig, args):
        w_, k_ = _intp_args(context, builder, sig, args)
        return _view(context, builder, sig.args[0], args[0], w_, [k_], view_type)

    return view_type(S, w, k), codegen


@intrinsic
def _rest(typingctx, S, w):
    """``S[w:]``, what is left of an arena for a callee, or ArenaFull when ``w`` is past its
    end (see :func:`_mat`)."""
    view_type = types.Array(S.dtype, 1, "C")

    def codegen(context, builder, sig, args):
        (w_,) = _intp_args(context, builder, sig, args)
        n = builder.extract_value(make_array(sig.args[0])(context, builder, args[0]).shape, 0)
        return _view(context, builder, sig.args[0], args[0], w_, [builder.sub(n, w_)], view_type)

    return view_type(S, w), codegen


def _at(name):
    """An intrinsic ``f(at, args)``: a call of the helper ``name`` (declared with
    :func:`_called_at`) at the address ``at[i]``, ``i`` its place in :data:`CALLED_AT`, with the
    tuple ``args`` (each cast to the declared type; a tuple that does not convert safely is a
    typing error), passing on what it raises. An address of 0 (the table not filled:
    :func:`hqp_bench.kernels.build.load` fills it) raises instead of calling.

    numba links a callee's code into its caller's module and optimises and emits it again
    there; a callee called at an address is built once, in its own library (cached like any
    other), and its caller's build neither waits for it nor repeats it. The heavy helpers are
    called this way, so the first build's two processes build them and :func:`run_program` at
    the same time (:func:`hqp_bench.kernels.build.load`). The addresses are this process's
    (:meth:`hqp_bench.kernels.workspace.Workspace.call` passes them); none is frozen into cached code."""
    slot = list(CALLED_AT).index(name)
    restype, argtypes = CALLED_AT[name], SIGNATURES[name]

    @intrinsic
    def call(typingctx, at, args):
        given = tuple(args)
        if len(given) != len(argtypes) or any(typingctx.can_convert(t, d) is None
                                               for t, d in zip(given, argtypes)):
            raise TypingError(f"{name} takes ({', '.join(map(str, argtypes))}), given "
                              f"({', '.join(map(str, given))})")

        def codegen(context, builder, sig, llargs):
            table = context.make_array(sig.args[0])(context, builder, llargs[0])
            address = builder.load(cgutils.gep(builder, table.data, slot))
            with cgutils.if_unlikely(builder, cgutils.is_null(builder, address)):
                context.call_conv.return_user_exc(
                    builder, RuntimeError, (f"no address for {name}: the kernel is called "
                                            "through hqp_bench.kernels.build, which fills them",))
            values = [context.cast(builder, builder.extract_value(llargs[1], i), t, d)
                      for i, (t, d) in enumerate(zip(sig.args[1], argtypes))]
            fnty = context.call_conv.get_function_type(restype, argtypes)
            callee = builder.inttoptr(address, fnty.as_pointer())
            status, res = context.call_conv.call_function(builder, callee, restype, argtypes,
                                                          values)
            with cgutils.if_unlikely(builder, status.is_error):
                context.call_conv.return_status_propagate(builder, status)
            return res

        return restype(at, args), codegen

    return call


@_declared(_V,)
def _zero(v):
    """``v[:] = 0`` (what np.zeros gave)."""
    for i in range(v.shape[0]):
        v[i] = 0.0


@_declared(_M,)
def _zero2(M):
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            M[i, j] = 0.0


@_declared(_IV, _I)
def _ifill(v, value):
    for i in range(v.shape[0]):
        v[i] = value


@_declared(_M,)
def _eye(M):
    """``M`` (square) set to the identity (what np.eye gave)."""
    _zero2(M)
    for i in range(M.shape[0]):
        M[i, i] = 1.0


@_declared(_V, _V)
def _copy(dst, src):
    """``dst[:] = src`` (same length) as a loop: numba compiles every array-to-array
    assignment with a shape-mismatch error path whose message formatting cost seconds of
    build time; the kernel's shapes always match."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@_declared(_M, _M)
def _copy2(dst, src):
    """``dst[:, :] = src`` (same shape) as a loop (see :func:`_copy`)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@_declared(_M, _M, _M)
def _mm(A, B, out):
    """``out = A @ B`` by loops (out (m, nb), not aliasing A or B; any layout, empty
    dimensions allowed; these matrices are tiny)."""
    m, kk = A.shape
    nb = B.shape[1]
    _zero2(out)
    for i in range(m):
        for t in range(kk):
            a = A[i, t]
            if a != 0.0:
                for j in range(nb):
                    out[i, j] += a * B[t, j]


@_declared(_M, _V, _V)
def _mv(A, v, out):
    """``out = A @ v`` (out (m,), not aliasing v)."""
    m, kk = A.shape
    for i in range(m):
        acc = 0.0
        for t in range(kk):
            acc += A[i, t] * v[t]
        out[i] = acc


@_declared(_MC, _MC)
def _mtm(E, out):
    """``out = Eᵀ E`` (out (k, k))."""
    m, kk = E.shape
    _zero2(out)
    for t in range(m):
        for i in range(kk):
            a = E[t, i]
            if a != 0.0:
                for j in range(kk):
                    out[i, j] += a * E[t, j]


@_declared(_M, _V, _V)
def _mtv(E, e, out):
    """``out = Eᵀ e`` (out (k,))."""
    m, kk = E.shape
    _zero(out)
    for t in range(m):
        a = e[t]
        for i in range(kk):
            out[i] += E[t, i] * a


@_declared(_M, _V, _V, _I, _V, _F)
def _feasible(C, lo, hi, mc, x, feas_tol):
    if mc == 0:
        return True
    worst = -np.inf
    n = x.shape[0]
    ok = True
    for i in range(mc):
        cx = 0.0
        for j in range(n):
            cx += C[i, j] * x[j]
        d = max(lo[i] - cx, cx - hi[i])
        if d > worst:
            worst = d
        tol = feas_tol * (1.0 + abs(cx))
        if cx < lo[i] - tol or cx > hi[i] + tol:
            ok = False
    if worst <= feas_tol:
        return True
    return ok


# ------------------------------------------------------------------ factorisations
@_declared(_MC, _MC, _MC)
def _jacobi(B, W, V):
    """One-sided (Hestenes) Jacobi SVD of B (m x p) into W (m x p) and V (p x p): B V = W, V
    orthogonal and the columns of W mutually orthogonal (their norms are the singular values).
    For the small matrices of a cascade it is several times faster than LAPACK's gesdd and as
    accurate."""
    m, p = B.shape
    _copy2(W, B)
    _eye(V)
    frob2 = 0.0
    for r in range(m):
        for j in range(p):
            frob2 += W[r, j] * W[r, j]
    floor = 1e-32 * frob2  # columns shorter than 1e-16 ||B|| are numerically zero: left alone
    for _ in range(40):
        rotated = False
        for i in range(p - 1):
            for j in range(i + 1, p):
                a = 0.0
                b = 0.0
                g = 0.0
                for r in range(m):
                    wi = W[r, i]
                    wj = W[r, j]
                    a += wi * wi
                    b += wj * wj
                    g += wi * wj
                if a <= floor or b <= floor or abs(g) <= 1e-15 * np.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for r in range(m):
                    wi = W[r, i]
                    wj = W[r, j]
                    W[r, i] = c * wi - s * wj
                    W[r, j] = s * wi + c * wj
                for r in range(p):
                    vi = V[r, i]
                    vj = V[r, j]
                    V[r, i] = c * vi - s * vj
                    V[r, j] = s * vi + c * vj
        if not rotated:
            break


@_declared(_MC, _F, _F, _S, _SI, _MC, _VC, _MC, _MC)
def _qr_factor(B, rank_tol, floor, S, SI, FV, fs, FU, FN):
    """The minimum-norm factors of a full-rank B (m x p) by Householder QR with column
    pivoting, as the reference's ``_factorise``: of Bᵀ when m <= p (wide), of B otherwise
    (tall). Full rank is accepted when ``|R_kk| > 1e3 rank_tol max(1, |R_11|)`` (the
    Faddeev-Kublanovskaya bound then implies the SVD's rank test) and, with ``floor`` > 0,
    when ``1 / ||R⁻¹||_F >= floor``, which proves ``σ_min(B) >= floor`` (``||R⁻¹||_2 <=
    ||R⁻¹||_F``). Returns (ok, k) and, when ok, the factors of rank k = min(m, p) in
    :func:`_min_norm_factor`'s buffers (``sr`` = 1).
    Scratch: the factor M, the reflectors V (r x k each, r = max(m, p)), Q (r x r), R⁻¹
    (k x k); the pivots (k ints)."""
    m, p = B.shape
    wide = m <= p
    r = p if wide else m
    k = m if wide else p
    M = _mat(S, 0, r, k)
    for i in range(r):
        for j in range(k):
            M[i, j] = B[j, i] if wide else B[i, j]
    perm = _vec(SI, 0, k)
    for j in range(k):
        perm[j] = j
    V = _mat(S, r * k, r, k)
    _zero2(V)
    for j in range(k):
        best = j
        bn = -1.0
        for c in range(j, k):
            acc = 0.0
            for i in range(j, r):
                acc += M[i, c] * M[i, c]
            if acc > bn:
                bn = acc
                best = c
        if best != j:
            for i in range(r):
                tmp = M[i, j]
                M[i, j] = M[i, best]
                M[i, best] = tmp
            tp = perm[j]
            perm[j] = perm[best]
            perm[best] = tp
        nx = np.sqrt(bn)
        if nx == 0.0:
            return False, 0
        alpha = -nx if M[j, j] >= 0.0 else nx
        vv = 0.0
        for i in range(j, r):
            V[i, j] = M[i, j]
        V[j, j] -= alpha
        for i in range(j, r):
            vv += V[i, j] * V[i, j]
        for c in range(j, k):
            dot = 0.0
            for i in range(j, r):
                dot += V[i, j] * M[i, c]
            f = 2.0 * dot / vv
            for i in range(j, r):
                M[i, c] -= f * V[i, j]
        for i in range(j + 1, r):
            M[i, j] = 0.0
        M[j, j] = alpha
    d0 = abs(M[0, 0])
    if not abs(M[k - 1, k - 1]) > 1e3 * rank_tol * max(1.0, d0):
        return False, 0
    # Q (r x r) = H_0 H_1 ... H_{k-1}
    Q = _mat(S, 2 * r * k, r, r)
    _eye(Q)
    for j in range(k - 1, -1, -1):
        vv = 0.0
        for i in range(j, r):
            vv += V[i, j] * V[i, j]
        for c in range(r):
            dot = 0.0
            for i in range(j, r):
                dot += V[i, j] * Q[i, c]
            f = 2.0 * dot / vv
            for i in range(j, r):
                Q[i, c] -= f * V[i, j]
    # X = R⁻¹ (k x k, upper triangular) by back substitution
    X = _mat(S, 2 * r * k + r * r, k, k)
    _zero2(X)
    for c in range(k):
        for i in range(c, -1, -1):
            acc = 1.0 if i == c else 0.0
            for t in range(i + 1, c + 1):
                acc -= M[i, t] * X[t, c]
            X[i, c] = acc / M[i, i]
    if floor > 0.0:
        fro = 0.0
        for i in range(k):
            for c in range(i, k):
                fro += X[i, c] * X[i, c]
        if fro * floor * floor > 1.0:
            return False, k
    for i in range(k):
        fs[i] = 1.0
    if wide:
        # Bᵀ[:, perm] = Q R: B[perm] = Rᵀ Q₁ᵀ, y = Q₁ R⁻ᵀ r[perm]; null(B) = Q₂
        for i in range(p):
            for j in range(k):
                FV[i, j] = Q[i, j]
        Urt = FU[:k, :m]
        _zero2(Urt)
        for i in range(k):
            for j in range(k):
                Urt[i, perm[j]] = X[j, i]
        for i in range(p):
            for j in range(p - k):
                FN[i, j] = Q[i, k + j]
        return True, k
    # B[:, perm] = Q₁ R: y[perm] = R⁻¹ Q₁ᵀ r
    Vr = FV[:, :k]
    _zero2(Vr)
    for i in range(k):
        for j in range(k):
            Vr[perm[i], j] = X[i, j]
    for i in range(k):
        for j in range(m):
            FU[i, j] = Q[j, i]
    return True, k


@njit(cache=True, _nrt=False)
def _damping_square(sig, smax, damping, band):
    """``λ²`` of a singular value ``sig`` (``σ_max`` = ``smax``) for ``Λ²`` = ``damping``:
    ``Λ² (1 - (σ / ε)²)²`` below ``ε = band max(1, σ_max)``, else 0
    (:func:`hqp_bench.qp.damping.damping_squares`)."""
    eps = band * max(1.0, smax)
    if damping <= 0.0 or sig >= eps:
        return 0.0
    t = sig / eps
    u = 1.0 - t * t
    return damping * u * u


@njit(cache=True, _nrt=False)
def _frobenius(B):
    """``||B||_F``."""
    acc = 0.0
    for i in range(B.shape[0]):
        for j in range(B.shape[1]):
            acc += B[i, j] * B[i, j]
    return np.sqrt(acc)


@_declared(_MC, _F, _F, _F, _S, _MC, _VC, _MC, _MC)
def _svd_factor(B, rank_tol, damping, band, S, FV, fs, FU, FN):
    """The factors of :func:`_min_norm_factor` by the Jacobi SVD, the rank ``σ > rank_tol
    max(1, σ_max)``; with ``damping`` (``Λ²``) > 0 each kept direction's step damped to ``σ /
    (σ² + λ²)`` (``fs`` = ``(σ² + λ²) / σ``; :mod:`hqp_bench.qp.damping`). Returns (rank, the
    largest fraction ``λ² / (σ² + λ²)`` of a step withheld). Scratch: W (m x p), V (p x p),
    σ (p)."""
    m, p = B.shape
    W = _mat(S, 0, m, p)
    V = _mat(S, m * p, p, p)
    sig = _vec(S, m * p + p * p, p)
    _jacobi(B, W, V)
    smax = 0.0
    for j in range(p):
        acc = 0.0
        for r in range(m):
            acc += W[r, j] * W[r, j]
        sig[j] = np.sqrt(acc)
        if sig[j] > smax:
            smax = sig[j]
    tol = rank_tol * max(1.0, smax)
    a = 0
    b = 0
    part = 0.0
    for j in range(p):
        if sig[j] > tol:
            _copy(FV[:, a], V[:, j])
            lam2 = _damping_square(sig[j], smax, damping, band)
            fs[a] = sig[j]
            if lam2 > 0.0:
                fs[a] = (sig[j] * sig[j] + lam2) / sig[j]
                part = max(part, lam2 / (sig[j] * sig[j] + lam2))
            for r in range(m):
                FU[a, r] = W[r, j] / sig[j]
            a += 1
        else:
            _copy(FN[:, b], V[:, j])
            b += 1
    return a, part


@_called_at(_I, _MC, _F, _S, _SI, _MC, _VC, _MC, _MC)
def _min_norm_factor(B, rank_tol, S, SI, FV, fs, FU, FN):
    """The minimum-norm factors of B (m x p), returning its rank r: with ``Vr = FV[:, :r]``,
    ``sr = fs[:r]``, ``Urt = FU[:r]`` and ``null = FN[:, :p - r]`` (FV, FN (p, p), fs (p,),
    FU (p, m) given by the caller), y = Vr @ ((Urt @ rhs) / sr) and null(B) = null.

    As the reference (``HierarchicalQP._factorise``): up to 7 rows and columns, a pivoted QR
    when it proves full rank (:func:`_qr_factor`); otherwise the rank is the SVD's,
    ``σ > rank_tol max(1, σ_max)``, by the Jacobi SVD (the reference takes LAPACK's; same
    rank test, same solution up to rounding). Scratch: W (m x p), V (p x p), σ (p)."""
    m, p = B.shape
    if m == 0 or p == 0:
        _eye(FN[:, :p])
        return 0
    if max(m, p) <= 7:
        ok, k = _qr_factor(B, rank_tol, 0.0, S, SI, FV, fs, FU, FN)
        if ok:
            return k
    rank, _ = _svd_factor(B, rank_tol, 0.0, 0.0, S, FV, fs, FU, FN)
    return rank


_min_norm_factor_at = _at("_min_norm_factor")  # by address (_at)


@_declared(_MC, _VC, _F, _S, _VC)
def _lstsq(K, rhs, rcond, S, out):
    """``out`` = the minimum-norm least squares solution of ``K out = rhs``
    (numpy.linalg.lstsq's answer: singular values below ``rcond σ_max`` dropped), by the
    Jacobi SVD; only for a singular KKT system. Scratch: W, V (p x p each), σ (p)."""
    m, p = K.shape
    W = _mat(S, 0, m, p)
    V = _mat(S, m * p, p, p)
    sig = _vec(S, m * p + p * p, p)
    _jacobi(K, W, V)
    smax = 0.0
    for j in range(p):
        acc = 0.0
        for r in range(m):
            acc += W[r, j] * W[r, j]
        sig[j] = np.sqrt(acc)
        smax = max(smax, sig[j])
    _zero(out)
    for j in range(p):
        if sig[j] > rcond * smax:
            c = 0.0
            for r in range(m):
                c += W[r, j] * rhs[r]
            c /= sig[j] * sig[j]
            for i in range(p):
                out[i] += V[i, j] * c


@_declared(_M, _V, _M, _V, _S, _V)
def _factor_solve(Vr, sr, Urt, r, S, out):
    """``out = Vr @ ((Urt @ r) / sr)``. Scratch: the rank's floats."""
    z = _vec(S, 0, sr.shape[0])
    _mv(Urt, r, z)
    for i in range(z.shape[0]):
        z[i] /= sr[i]
    _mv(Vr, z, out)


@_declared(_MC, _VC, _MC, _VC)
def _lu_solve(K, rhs, a, b):
    """Gaussian elimination with partial pivoting (LAPACK dgesv's algorithm) of ``K x = rhs``
    in the copies ``a`` (n x n) and ``b`` (n,), the solution left in ``b``; False when a pivot
    is exactly zero (dgesv's info > 0)."""
    n = K.shape[0]
    _copy2(a, K)
    _copy(b, rhs)
    for c in range(n):
        piv = c
        best = abs(a[c, c])
        for r in range(c + 1, n):
            v = abs(a[r, c])
            if v > best:
                best = v
                piv = r
        if best == 0.0:
            return False
        if piv != c:
            for j in range(n):
                t = a[c, j]
                a[c, j] = a[piv, j]
                a[piv, j] = t
            t = b[c]
            b[c] = b[piv]
            b[piv] = t
        inv = 1.0 / a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, n):
                    a[r, j] -= f * a[c, j]
                b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, n):
            acc -= a[c, j] * b[j]
        b[c] = acc / a[c, c]
    return True


# ------------------------------------------------------------------ the level QP
@_declared(_MC, _VC, _MC, _VC, _VC, _VC, _VC, _VC, _B, _F, _S, _SI, _VC, _IC)
def _polish(E, e, G, lo, hi, lo_r, hi_r, v, cold, feas_tol, S, SI, v_out, strong):
    """Exact ``min ||E v - e||`` s.t. ``lo <= G v <= hi`` by primal active-set steps from ``v``
    (HierarchicalQP._polish). Returns settled; the solution goes to ``v_out`` (nv,), the
    strong rows (a multiplier well above zero) to ``strong`` (mg,) as 0/1.

    Scratch: EᵀE (nv x nv), Eᵀe (nv), G v before and after the step (mg each), the KKT
    matrix and right-hand side (at most nk = nv + mg square), their LU copies, the least
    squares answer (nk), the SVD's scratch for that; ints: the bounds held at lower and at
    upper, the active row indices (mg each)."""
    nv = E.shape[1]
    mg = G.shape[0]
    nk = nv + mg
    EtE = _mat(S, 0, nv, nv)
    w = nv * nv
    Ete = _vec(S, w, nv)
    w += nv
    gv = _vec(S, w, mg)
    w += mg
    gn = _vec(S, w, mg)
    w += mg
    wK = w
    w += nk * nk
    wr = w
    w += nk
    wa = w
    w += nk * nk
    wb = w
    w += nk
    wl = w
    w += nk
    at_lo = _vec(SI, 0, mg)
    at_hi = _vec(SI, mg, mg)
    idx = _vec(SI, 2 * mg, mg)
    _mtm(E, EtE)
    _mtv(E, e, Ete)
    tr = 0.0
    for i in range(nv):
        tr += EtE[i, i]
    delta = 1e-12 * max(1.0, tr / max(nv, 1))
    for i in range(nv):
        EtE[i, i] += delta
    _mv(G, v, gv)
    n_act = 0
    for i in range(mg):
        tol = 1e-5 * (1.0 + abs(gv[i]))
        at_lo[i] = 1 if gv[i] - lo_r[i] <= tol else 0
        at_hi[i] = 1 if (hi_r[i] - gv[i] <= tol) and at_lo[i] == 0 else 0
        if at_lo[i] or at_hi[i]:
            n_act += 1
    last = -1
    if cold and n_act > 1:
        best = -np.inf
        for i in range(mg):
            if at_lo[i] or at_hi[i]:
                d = max(lo_r[i] - gv[i], gv[i] - hi_r[i])
                if last < 0 or d > best:
                    best = d
                    last = i
        keep_lo, keep_hi = at_lo[last], at_hi[last]
        _ifill(at_lo, 0)
        _ifill(at_hi, 0)
        at_lo[last] = keep_lo
        at_hi[last] = keep_hi
    scale = 1.0
    amax = 0.0
    for i in range(nv):
        if abs(Ete[i]) > amax:
            amax = abs(Ete[i])
    scale += amax
    _ifill(strong, 0)
    for _ in range(_POLISH_ITER):
        k = 0
        for i in range(mg):
            if at_lo[i] or at_hi[i]:
                idx[k] = i
                k += 1
        nkk = nv + k
        K = _mat(S, wK, nkk, nkk)
        rhs = _vec(S, wr, nkk)
        _zero2(K)
        _zero(rhs)
        _copy2(K[:nv, :nv], EtE)
        _copy(rhs[:nv], Ete)
        for a in range(k):
            i = idx[a]
            for j in range(nv):
                K[nv + a, j] = G[i, j]
                K[j, nv + a] = G[i, j]
            rhs[nv + a] = lo[i] if at_lo[i] else hi[i]
        sol = _vec(S, wb, nkk)
        a_lu = _mat(S, wa, nkk, nkk)
        ok = _lu_solve(K, rhs, a_lu, sol)
        if ok:
            big = 0.0
            fin = True
            for i in range(sol.shape[0]):
                if not np.isfinite(sol[i]):
                    fin = False
                elif abs(sol[i]) > big:
                    big = abs(sol[i])
            ok = fin and big <= 1e12 * scale
        if not ok:
            sol = _vec(S, wl, nkk)
            _lstsq(K, rhs, 2.220446049250313e-16 * nkk, _rest(S, w), sol)
        v_new = sol[:nv]
        if k:
            worst_res = -2.0
            worst = -1
            bad = False
            for a in range(k):
                i = idx[a]
                t = lo[i] if at_lo[i] else hi[i]
                gx = 0.0
                for j in range(nv):
                    gx += G[i, j] * v_new[j]
                res = abs(gx - t)
                if res > feas_tol * (1.0 + abs(t)):
                    bad = True
                if i == last:
                    res = -1.0
                if res > worst_res:
                    worst_res = res
                    worst = i
            if bad:
                at_lo[worst] = 0
                at_hi[worst] = 0
                continue
        _mv(G, v_new, gn)
        vmax = -np.inf
        vi = -1
        for i in range(mg):
            ftol = 1e-9 * (1.0 + abs(gn[i]))
            d = max(lo_r[i] - ftol - gn[i], gn[i] - hi_r[i] - ftol)
            if d > vmax or vi < 0:
                vmax = d
                vi = i
        if mg and vmax > 0:
            if gn[vi] < lo_r[vi]:
                at_lo[vi] = 1
            else:
                at_hi[vi] = 1
            last = vi
            continue
        if not k:
            _copy(v_out, v_new)
            return True
        ltol = 1e-9 * scale
        wmax = -np.inf
        wi = -1
        for a in range(k):
            i = idx[a]
            lam = -sol[nv + a]
            wv = -lam if at_lo[i] else lam
            if wv > wmax or wi < 0:
                wmax = wv
                wi = i
        if wmax <= ltol:
            for a in range(k):
                if abs(sol[nv + a]) > 1e3 * ltol:
                    strong[idx[a]] = 1
            _copy(v_out, v_new)
            return True
        at_lo[wi] = 0
        at_hi[wi] = 0
    _copy(v_out, v)
    return False


@_called_at(types.Tuple((_B, _I, _F)), _VC, _MC, _I, _MC, _VC, _MC, _VC, _VC, _MC, _VC, _VC, _I,
            _VC, _B, _B, _F, _F, _F, _F, _F, _S, _SI, _VC, _IC, _IC)
def _level_qp(x_p, Z, p, Ae, be, Ai, li, ui, C, c_lo, c_hi, mc, y_guess, has_guess,
              min_norm, feas_tol, relax_tol, rank_tol, damping, band, S, SI, y_out, own, inh):
    """One level as a QP in ``v = (y, s)`` (HierarchicalQP._solve_level_qp), by the exact
    active-set step; ``damping`` (``Λ²``) > 0 adds the damping rows ``λ_i v_iᵀ y`` of the SVD
    of ``Ae Z`` to the objective (:mod:`hqp_bench.qp.damping`). Returns (settled, m_c, the
    fraction of a step the damping withholds) and writes y (p,) to ``y_out``, the strong rows of
    the level's Ai to ``own`` (mi,) as 0/1, the strong inherited row indices into C (−1 for
    the others) to ``inh[:m_c]`` (``inh`` at least mc long), m_c the inherited rows a free
    direction reaches.

    Scratch: C Z (mc x p), the constraint matrix G (mg x nv) with its bounds, slacks and
    relaxed bounds (mg each), Ai Z (mi x p), Ai x_p (mi), the objective E, e (at most
    (me + mi + p) x nv), Ae Z, Ae x_p and its residual (me), the SVD of Ae Z when damped
    (me x p, p x p, p), the start and the answer (nv each), then :func:`_polish`'s; ints: the
    reached rows (mc) and the strong flags (mg)."""
    n = x_p.shape[0]
    mi = Ai.shape[0]
    Zp = Z[:, :p]
    # inherited rows that a free direction reaches
    CZall = _mat(S, 0, mc, p)
    w = mc * p
    _mm(C[:mc], Zp, CZall)
    reach = _vec(SI, 0, mc)
    wi = mc
    m_c = 0
    for i in range(mc):
        big = 0.0
        for j in range(p):
            if abs(CZall[i, j]) > big:
                big = abs(CZall[i, j])
        if big > 1e-12:
            reach[m_c] = i
            m_c += 1
    mg = mi + m_c
    nv = p + mi
    G = _mat(S, w, mg, nv)
    w += mg * nv
    _zero2(G)
    lo_all = _vec(S, w, mg)
    w += mg
    hi_all = _vec(S, w, mg)
    w += mg
    slack = _vec(S, w, mg)
    w += mg
    _zero(slack)
    if mi:
        AiZ = _mat(S, w, mi, p)
        ax = _vec(S, w + mi * p, mi)
        _mm(Ai, Zp, AiZ)
        _mv(Ai, x_p, ax)
        for a in range(mi):
            for j in range(p):
                G[a, j] = AiZ[a, j]
            G[a, p + a] = 1.0
            lo_all[a] = li[a] - ax[a]
            hi_all[a] = ui[a] - ax[a]
        w += mi * p + mi
    for b in range(m_c):
        i = reach[b]
        cx = 0.0
        for j in range(n):
            cx += C[i, j] * x_p[j]
        s = relax_tol * (1.0 + abs(cx))
        slack[mi + b] = s
        for j in range(p):
            G[mi + b, j] = CZall[i, j]
        lo_all[mi + b] = c_lo[i] - cx - s
        hi_all[mi + b] = c_hi[i] - cx + s
    for a in range(mg):
        lo_all[a] = min(max(lo_all[a], -_BIG), _BIG)
        hi_all[a] = min(max(hi_all[a], -_BIG), _BIG)
    lo_x = _vec(S, w, mg)
    w += mg
    hi_x = _vec(S, w, mg)
    w += mg
    _copy(lo_x, lo_all)
    _copy(hi_x, hi_all)
    for a in range(mi, mg):
        lo_x[a] += slack[a]
        hi_x[a] -= slack[a]
    part = 0.0
    if min_norm:
        E = _mat(S, w, p, p)
        w += p * p
        e = _vec(S, w, p)
        w += p
        _eye(E)
        _zero(e)
    else:
        me = Ae.shape[0]
        Be = _mat(S, w, me, p)
        w += me * p
        re = _vec(S, w, me)
        w += me
        _mm(Ae, Zp, Be)
        _mv(Ae, x_p, re)
        for a in range(me):
            re[a] = be[a] - re[a]
        nd = 0  # damped directions
        dm = me if damping > 0.0 else 0  # the SVD's scratch, when damped
        dp = p if damping > 0.0 else 0
        W = _mat(S, w, dm, dp)
        w += dm * dp
        V = _mat(S, w, dp, dp)
        w += dp * dp
        sig = _vec(S, w, dp)
        w += dp
        lam = _vec(S, w, dp)
        w += dp
        if damping > 0.0 and me > 0:
            _jacobi(Be, W, V)
            smax = 0.0
            for j in range(p):
                acc = 0.0
                for r in range(me):
                    acc += W[r, j] * W[r, j]
                sig[j] = np.sqrt(acc)
                smax = max(smax, sig[j])
            tol = rank_tol * max(1.0, smax)
            for j in range(p):
                lam[j] = 0.0
                if sig[j] > tol:
                    lam[j] = _damping_square(sig[j], smax, damping, band)
                    if lam[j] > 0.0:
                        part = max(part, lam[j] / (sig[j] * sig[j] + lam[j]))
                        nd += 1
        E = _mat(S, w, me + mi + nd, nv)
        w += (me + mi + nd) * nv
        e = _vec(S, w, me + mi + nd)
        w += me + mi + nd
        _zero2(E)
        _zero(e)
        _copy2(E[:me, :p], Be)
        _copy(e[:me], re)
        for a in range(mi):
            E[me + a, p + a] = 1.0
        if nd:
            d = me + mi
            for j in range(dp):
                if lam[j] > 0.0:
                    rt = np.sqrt(lam[j])
                    for i in range(p):
                        E[d, i] = rt * V[i, j]
                    d += 1
    v0 = _vec(S, w, nv)
    w += nv
    _zero(v0)
    if has_guess:
        _copy(v0[:p], y_guess)
    if mi:
        for a in range(mi):
            r = 0.0
            for j in range(p):
                r += G[a, j] * v0[j]
            v0[p + a] = min(max(r, lo_all[a]), hi_all[a]) - r
    v = _vec(S, w, nv)
    w += nv
    strong = _vec(SI, wi, mg)
    wi += mg
    settled = _polish(E, e, G, lo_x, hi_x, lo_all, hi_all, v0, True, feas_tol, _rest(S, w),
                      _rest(SI, wi), v, strong)
    for a in range(mi):
        own[a] = strong[a]
    for b in range(m_c):
        inh[b] = reach[b] if strong[mi + b] else -1
    _copy(y_out, v[:p])
    return settled, m_c, part


# ------------------------------------------------------------------ null-space updates
@_declared(_V, _M, _I, _V, _S)
def _orthogonalise(x, Z, p, out, S):
    """``out = x - Z_p Z_pᵀ x`` (the component of x in span(Z[:, :p]) removed); out does not
    alias x. Scratch: p floats."""
    n = x.shape[0]
    if p == 0:
        _copy(out[:], x)
        return
    c = _vec(S, 0, p)
    _mtv(Z[:, :p], x, c)
    for i in range(n):
        acc = x[i]
        for j in range(p):
            acc -= Z[i, j] * c[j]
        out[i] = acc


@_called_at(_I, _M, _I, _M, _F, _V, _V, _S, _SI, _IC)
def _null_update(Z, p, P, rank_tol, x, xp_out, S, SI, fns):
    """Z <- Z null(P Z) (columns 0..p'-1), x_p <- x minus its component in span(Z'); returns p'.
    Scratch: P Z (m x p), its factors (3 p x p + p x m + p), the new basis (n x p). ``fns``:
    as :func:`run_program`'s (the factors by address)."""
    n = Z.shape[0]
    m = P.shape[0]
    B = _mat(S, 0, m, p)
    w = m * p
    FV = _mat(S, w, p, p)
    w += p * p
    fs = _vec(S, w, p)
    w += p
    FU = _mat(S, w, p, m)
    w += p * m
    FN = _mat(S, w, p, p)
    w += p * p
    _mm(P, Z[:, :p], B)
    rank = _min_norm_factor_at(fns, (B, rank_tol, _rest(S, w), SI, FV, fs, FU, FN))
    q = p - rank
    if q:
        Znew = _mat(S, w, n, q)
        _mm(Z[:, :p], FN[:, :q], Znew)
        _copy2(Z[:, :q], Znew)
    _orthogonalise(x, Z, q, xp_out, _rest(S, w))
    return q


@njit(cache=True, _nrt=False)
def _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, k_from, j_from, k_to, j_to):
    n = sZ.shape[2]
    _copy(sx[k_to, j_to], sx[k_from, j_from])
    _copy(sxp[k_to, j_to], sxp[k_from, j_from])
    p = sp[k_from, j_from]
    sp[k_to, j_to] = p
    for i in range(n):
        for j in range(p):
            sZ[k_to, j_to, i, j] = sZ[k_from, j_from, i, j]
    mc = smc[k_from, j_from]
    smc[k_to, j_to] = mc
    if k_from != k_to:
        _copy2(sC[k_to, :mc], sC[k_from, :mc])
        _copy(sclo[k_to, :mc], sclo[k_from, :mc])
        _copy(schi[k_to, :mc], schi[k_from, :mc])


@njit(cache=True, _nrt=False)
def _blend_bounds(A, lo, hi, beta, ref_x, r0, r1, lo_b, hi_b):
    """Rows r0:r1 of a level blended towards the offset solution ``ref_x`` (eq. 11/17:
    ``β l + (1-β) A x_ref`` for each finite bound), into ``lo_b``/``hi_b``."""
    n = A.shape[1]
    for a in range(r0, r1):
        rv = 0.0
        for j in range(n):
            rv += A[a, j] * ref_x[j]
        bb = beta[a]
        lo_b[a] = bb * lo[a] + (1.0 - bb) * rv if np.isfinite(lo[a]) else lo[a]
        hi_b[a] = bb * hi[a] + (1.0 - bb) * rv if np.isfinite(hi[a]) else hi[a]


@njit(cache=True, _nrt=False)
def _stack_cascade(rows, lo, hi, bt, prm, rmap, g0, r0, m):
    """A cascade's rows stacked from the tick's rows: row ``r0 + i`` is row ``rmap[g0 + i, 0]``
    with the β of ``prm[rmap[g0 + i, 1]]`` (a row may be its own source)."""
    for i in range(m):
        src = rmap[g0 + i, 0]
        if src != r0 + i:
            _copy(rows[r0 + i], rows[src])
            lo[r0 + i] = lo[src]
            hi[r0 + i] = hi[src]
        bt[r0 + i] = prm[rmap[g0 + i, 1]]


@njit(cache=True, _nrt=False)
def _rows_ok(rows, lo, hi, end):
    """The index of the first of rows[:end] that is not finite or whose bounds are NaN,
    unreachable (lower = +inf, upper = -inf) or crossed (lower > upper); -1 if none."""
    n = rows.shape[1]
    for i in range(end):
        if not (lo[i] <= hi[i]) or lo[i] == np.inf or hi[i] == -np.inf:
            return i
        for j in range(n):
            if not np.isfinite(rows[i, j]):
                return i
    return -1


# run_program's calls of the heavy helpers, by address (_at)
_level_qp_at = _at("_level_qp")
_null_update_at = _at("_null_update")


@njit(cache=True, _nrt=False)
def _ref_weight(prm, meta, c):
    """The reference weight ``w`` of cascade c (1: not a reference; see run_program)."""
    slot = meta[c, META_WEIGHT_SLOT]
    return prm[slot] if slot >= 0 else 1.0


@njit(cache=True, _nrt=False)
def run_program(rows, fb, lv, rmap, refx, xs, meta, pref, refmap, roots, sX, sZ, sI, sC, sCb,
                prm, out, M, h, tau_max, tq, S, SI, fns):
    """Every cascade a tick needs, in one call: the kernel's one entry (a
    :class:`~hqp_bench.transition.program.TickProgram`, or the one-cascade program of
    :meth:`~hqp_bench.kernels.workspace.Workspace.run`).

    **Tables.** The rows of the tick are written once, per task, into ``rows``, bounds in
    ``fb[0:2]``; ``rows[hr0:hr0 + mh]`` are the hard rows. Each cascade ``c`` stacks its
    levels' rows from there (``rmap[i] = (source row, β index into prm)``) into its own rows
    ``meta[c, META_FIRST_ROW]`` on (``META_ROWS`` of them). ``meta[c]`` (columns ``META_*`` of
    :mod:`hqp_bench.kernels.build`) = (first row, rows, first lv column, levels, first refx row,
    offsets, first rmap row, mh, hr0, snapshot slot, start slot, start level, first level to
    solve, reference weight slot); ``lv`` (4, ·): per level row offsets (relative to the
    cascade), offset index, and (written) the freedom entering each level and its level
    solves; ``refx`` rows: the offsets' solutions, last column 1 once known;
    ``refmap[meta[c, META_FIRST_REF] + r]`` the cascade of offset r (−1: not in this program,
    the caller supplies it);
    ``xs[c]`` the solution of cascade c; ``pref[c, c2]`` the levels c and c2 have in common.
    ``fb[3:5]`` receive the bounds used (blended where blended). ``prm`` = the header (slots
    ``PRM_*`` of :mod:`hqp_bench.kernels.codes`: rank_tol, feas_tol, relax_tol, the damping's
    λ_max² and band, the Λ² of the cascades of weight 1), then the β values the rows index.

    **Reference weight.** ``meta[c, META_WEIGHT_SLOT]`` names the ``prm`` slot of the weight
    ``w = 1 - β`` with which cascade c's solution enters the blended rows offset by it (−1: c is
    not such a reference, or its caller widened its hard rows itself). A reference cascade
    takes the two-sided hard inequality rows widened about their middle by ``1 / w`` (``w =
    0``: left out): the offset term ``(1 - β) A x_ref`` is then bounded by the limits
    themselves, and a reference whose weighted torque stays within them never touches its
    widened rows (``docs/transitions.md``, "Torque limits in the reference cascades"). Its
    equality levels are damped near a rank loss with ``Λ² = λ_max² (1 - w)``
    (:mod:`hqp_bench.qp.damping`: the closed form by :func:`_svd_factor`, the level QP with
    damping rows); the other cascades with ``prm[PRM_BLEND_DAMPING]`` (the blended cascade of
    a transition; 0 outside one). Cascades of different weights share no snapshot.

    **Order.** The cascades of ``roots`` are solved, and those they turn out to need. A
    cascade starts from the longest prefix (``pref``) of a cascade already solved or started
    this call (start slot −2), or from the snapshot the table names (start slot ≥ 0: slot and
    level; −1: the hard rows). It stops where a blended level that still has freedom needs its
    offset cascade, which is solved first (a stack, not recursion), and resumes from its own
    snapshot; a blended level with no freedom left needs none. An offset not in the program
    (refmap −1) ends the call with status ``NEED_REF``.

    **A cascade** (the reference's begin / push / finish, see the module docstring): the hard
    rows' equality rows pinned and their inequality rows inherited (snapshot 0), each level
    closed-form or by the level QP, then the minimum-norm finish. The state after level ``i``
    is snapshot ``i + 1`` of the cascade's slot.

    **Dynamics** (eq. 6), when ``M`` (n, n) is given (else 0 × 0): with ``τ_max`` (n) the
    hard rows are the torque limits, written here first (``rows[hr0 + i] = M[i]``, ``-τ_max -
    h <= · <= τ_max - h``); once a one-root program is solved, ``tq[0]`` = its q̈ and ``tq[1]``
    = ``M q̈ + h``, clipped to ``±τ_max`` if given (the hard rows hold to the solver's
    tolerance, about 1e-7 relative: the clip takes off that rounding); status ``NON_FINITE``
    if either is not finite. With a third row, ``tq[2, 0]`` = the largest ``|τ_i| / τ_max,i``
    of the reference cascades solved (:func:`_reference_excess`) and ``tq[2, 1]`` the largest
    fraction of a least-squares step the damping withheld (reference and blended cascades).

    ``out`` = status, cascade, level, level solves (summed over the cascades), cascade runs,
    offset needed (NEED_REF), then one flag per cascade (solved). ``S`` (float64) and ``SI``
    (int64) are the scratch arenas (see the module docstring; the first 4 C + 1 ints hold this
    function's bookkeeping: the level each cascade has reached, the offset it waits for, solved
    flags, the stack of cascades), and a call that raises
    :class:`~hqp_bench.kernels.workspace.ArenaFull` can be repeated with larger ones. ``fns`` holds the
    addresses of the helpers of :data:`CALLED_AT`, in its order (:func:`_at`).
    """
    NC = meta.shape[0]
    n = rows.shape[1]
    mh = meta[0, META_HARD_ROWS]
    hr0 = meta[0, META_HARD_START]
    HA = rows[hr0:hr0 + mh]
    hlo = fb[0][hr0:hr0 + mh]
    hhi = fb[1][hr0:hr0 + mh]
    rank_tol = prm[PRM_RANK_TOL]
    feas_tol = prm[PRM_FEAS_TOL]
    relax_tol = prm[PRM_RELAX_TOL]
    band = prm[PRM_BAND]
    withheld = 0.0  # the largest fraction of a step the damping withheld this call
    sx = sX[0]
    sxp = sX[1]
    sp = sI[0]
    smc = sI[1]
    sclo = sCb[0]
    schi = sCb[1]
    reached = _vec(SI, 0, NC)
    pending = _vec(SI, NC, NC)
    done = _vec(SI, 2 * NC, NC)
    stk = _vec(SI, 3 * NC, NC + 1)
    SI = _rest(SI, 4 * NC + 1)
    _ifill(reached, -1)
    _ifill(pending, -1)
    _ifill(done, 0)
    out[0] = SOLVED
    out[1] = -1
    out[2] = -1
    out[3] = 0
    out[4] = 0
    out[5] = -1
    for c in range(NC):
        out[6 + c] = 0
    flo = fb[0]
    fhi = fb[1]
    fbt = fb[2]
    if tau_max.shape[0] and M.shape[0]:  # the torque limits as the hard rows
        for i in range(mh):
            for j in range(n):
                HA[i, j] = M[i, j]
            hlo[i] = -tau_max[i] - h[i]
            hhi[i] = tau_max[i] - h[i]
    bad = _rows_ok(rows, flo, fhi, hr0 + mh)  # the tick's rows as written (nothing checks them)
    if bad >= 0:
        out[0] = BAD_ROWS
        out[2] = bad
        return
    for ri in range(roots.shape[0]):
        top = 0
        stk[top] = roots[ri]
        top += 1
        while top > 0:
            c = stk[top - 1]
            if done[c]:
                top -= 1
                continue
            cr0 = meta[c, META_FIRST_ROW]
            cm = meta[c, META_ROWS]
            l0 = meta[c, META_FIRST_LEVEL]
            L = meta[c, META_LEVELS]
            f0 = meta[c, META_FIRST_REF]
            nr = meta[c, META_REFS]
            k = meta[c, META_SLOT]
            if reached[c] < 0:
                # first visit: stack the cascade's rows and pick where it starts
                _stack_cascade(rows, flo, fhi, fbt, prm, rmap, meta[c, META_FIRST_RMAP], cr0, cm)
                for r in range(nr):
                    if refmap[f0 + r] >= 0:
                        refx[f0 + r, n] = 0.0
                if meta[c, META_START_SLOT] > -2:
                    src_k = meta[c, META_START_SLOT]
                    src_j = meta[c, META_START_LEVEL]
                    j0 = meta[c, META_FIRST_TO_SOLVE]
                else:
                    best = -1
                    blen = -1
                    for c2 in range(NC):
                        if reached[c2] >= 0 and _ref_weight(prm, meta, c2) == _ref_weight(
                                prm, meta, c):
                            ln = min(pref[c, c2], reached[c2])
                            if ln > blen:
                                blen = ln
                                best = c2
                    if best < 0:
                        src_k, src_j, j0 = -1, 0, 0
                    else:
                        src_k, src_j, j0 = meta[best, META_SLOT], blen, blen
            else:
                if pending[c] >= 0:
                    r = pending[c]
                    oc = refmap[f0 + r]
                    for j in range(n):
                        refx[f0 + r, j] = xs[oc, j]
                    refx[f0 + r, n] = 1.0
                    pending[c] = -1
                src_k, src_j, j0 = k, reached[c], reached[c]
            # the cascade's views
            A = rows[cr0:cr0 + cm]
            lo = flo[cr0:cr0 + cm]
            hi = fhi[cr0:cr0 + cm]
            lo_b = fb[3][cr0:cr0 + cm]
            hi_b = fb[4][cr0:cr0 + cm]
            starts = lv[0][l0:l0 + L + 1]
            ref_of = lv[1][l0:l0 + L + 1]
            freedom = lv[2][l0:l0 + L + 1]
            nqp = lv[3][l0:l0 + L + 1]
            refs = refx[f0:f0 + nr]
            beta = fbt[cr0:cr0 + cm]
            x_out = xs[c]
            # damped near a rank loss: a reference cascade of weight w < 1 by Λ² = λ_max² (1 - w),
            # the others by the header's (the blended cascade of a transition)
            w_c = _ref_weight(prm, meta, c)
            damping = (prm[PRM_DAMPING] * (1.0 - max(w_c, 0.0)) if w_c < 1.0
                       else prm[PRM_BLEND_DAMPING])
            C = sC[k]
            clo = sclo[k]
            chi = schi[k]
            st = SOLVED
            at = -1
            need = -1
            solves = 0
            if src_k < 0:
                # snapshot 0 from the hard rows: equality rows pinned, inequality rows inherited
                j0 = 0
                Z = sZ[k, 0]
                for i in range(n):
                    sx[k, 0, i] = 0.0
                    sxp[k, 0, i] = 0.0
                _eye(Z)
                sp[k, 0] = n
                smc[k, 0] = 0
                n_eq = 0
                for i in range(mh):
                    if hlo[i] == hhi[i]:
                        n_eq += 1
                if n_eq:
                    P = _mat(S, 0, n_eq, n)
                    w = n_eq * n
                    t = _vec(S, w, n_eq)
                    w += n_eq
                    a = 0
                    for i in range(mh):
                        if hlo[i] == hhi[i]:
                            _copy(P[a], HA[i])
                            t[a] = hlo[i]
                            a += 1
                    FV = _mat(S, w, n, n)
                    w += n * n
                    fs = _vec(S, w, n)
                    w += n
                    FU = _mat(S, w, n, n_eq)
                    w += n * n_eq
                    FN = _mat(S, w, n, n)
                    w += n * n
                    xn = _vec(S, w, n)
                    w += n
                    res = _vec(S, w, n_eq)
                    w += n_eq
                    r = _min_norm_factor_at(fns, (P, rank_tol, _rest(S, w), SI, FV, fs, FU,
                                                  FN))
                    _factor_solve(FV[:, :r], fs[:r], FU[:r], t, _rest(S, w), xn)
                    _mv(P, xn, res)
                    for a in range(n_eq):
                        if abs(res[a] - t[a]) > feas_tol * (1.0 + abs(t[a])):
                            st = INFEASIBLE
                    q = n - r
                    _copy2(Z[:, :q], FN[:, :q])
                    sp[k, 0] = q
                    _orthogonalise(xn, Z, q, sxp[k, 0], _rest(S, w))
                    _copy(sx[k, 0], sxp[k, 0])
                mc = 0
                # a reference cascade: its two-sided hard rows widened by 1 / w (see above)
                w_ref = _ref_weight(prm, meta, c)
                wide = w_ref < 1.0
                if st == SOLVED:
                    for i in range(mh):
                        lo_i = hlo[i]
                        hi_i = hhi[i]
                        if lo_i != hi_i and (np.isfinite(lo_i) or np.isfinite(hi_i)):
                            if wide and np.isfinite(lo_i) and np.isfinite(hi_i):
                                if w_ref <= 0.0:
                                    continue  # weight 0: the row is left out
                                mid = 0.5 * (lo_i + hi_i)
                                half = 0.5 * (hi_i - lo_i) / w_ref
                                lo_i = mid - half
                                hi_i = mid + half
                            _copy(C[mc], HA[i])
                            clo[mc] = lo_i
                            chi[mc] = hi_i
                            mc += 1
                    smc[k, 0] = mc
                if st == SOLVED and mc and not _feasible(C, clo, chi, mc, sx[k, 0], feas_tol):
                    # the minimum-norm point of the inherited rows (a level QP with no rows of
                    # its own)
                    solves = 1
                    p = sp[k, 0]
                    xp = sxp[k, 0]
                    empty = _mat(S, 0, 0, n)
                    none = _vec(S, 0, 0)
                    guess = _vec(S, 0, p)
                    _zero(guess)
                    y = _vec(S, p, p)
                    xb = _vec(S, 2 * p, n)
                    w = 2 * p + n
                    own = _vec(SI, 0, 0)
                    inh = _vec(SI, 0, mc)
                    settled, _, _ = _level_qp_at(fns, (xp, Z, p, empty, none, empty, none, none,
                                                       C, clo, chi, mc, guess, False, True,
                                                       feas_tol, relax_tol, rank_tol, 0.0, 0.0,
                                                       _rest(S, w), _rest(SI, mc), y, own, inh))
                    if settled:
                        _mv(Z[:, :p], y, xb)
                        for i in range(n):
                            xb[i] = xp[i] + xb[i]
                        _copy(sx[k, 0], xb)
                        _orthogonalise(xb, Z, p, sxp[k, 0], _rest(S, w))
                    else:
                        st = UNSETTLED
                        at = -1
            elif src_k != k or src_j != j0:
                _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, src_k, src_j, k, j0)
            for i in range(j0, L):
                if st != SOLVED:
                    break
                r0 = starts[i]
                r1 = starts[i + 1]
                # the state after level i starts as a copy of the state before it
                _copy_snapshot(sx, sxp, sZ, sp, sC, sclo, schi, smc, k, i, k, i + 1)
                p = sp[k, i]
                freedom[i] = p
                nqp[i] = 0
                x = sx[k, i + 1]
                xp = sxp[k, i + 1]
                Z = sZ[k, i + 1]
                mc = smc[k, i]
                ref = ref_of[i]
                if p == 0 or ref < 0:
                    for a in range(r0, r1):
                        lo_b[a] = lo[a]
                        hi_b[a] = hi[a]
                elif refs[ref, n] == 0.0:
                    st = NEED_REF
                    at = i
                    need = ref
                    break
                else:
                    _blend_bounds(A, lo, hi, beta, refs[ref], r0, r1, lo_b, hi_b)
                if p == 0:
                    continue
                n_eq = 0
                n_in = 0
                for a in range(r0, r1):
                    if lo_b[a] == hi_b[a]:
                        n_eq += 1
                    elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                        n_in += 1
                if n_eq == 0 and n_in == 0:
                    continue
                nqp[i] = 1
                solves += 1
                Ae = _mat(S, 0, n_eq, n)
                w = n_eq * n
                be = _vec(S, w, n_eq)
                w += n_eq
                Ai = _mat(S, w, n_in, n)
                w += n_in * n
                li = _vec(S, w, n_in)
                w += n_in
                ui = _vec(S, w, n_in)
                w += n_in
                ie = 0
                ii = 0
                for a in range(r0, r1):
                    if lo_b[a] == hi_b[a]:
                        _copy(Ae[ie], A[a])
                        be[ie] = lo_b[a]
                        ie += 1
                    elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                        _copy(Ai[ii], A[a])
                        li[ii] = lo_b[a]
                        ui[ii] = hi_b[a]
                        ii += 1
                Zp = Z[:, :p]
                y = _vec(S, w, p)
                w += p
                _zero(y)
                if n_in == 0:
                    # closed form: minimum-norm least squares in the null space
                    B = _mat(S, w, n_eq, p)
                    w2 = w + n_eq * p
                    FV = _mat(S, w2, p, p)
                    w2 += p * p
                    fs = _vec(S, w2, p)
                    w2 += p
                    FU = _mat(S, w2, p, n_eq)
                    w2 += p * n_eq
                    FN = _mat(S, w2, p, p)
                    w2 += p * p
                    rb = _vec(S, w2, n_eq)
                    w2 += n_eq
                    x_try = _vec(S, w2, n)
                    w2 += n
                    _mm(Ae, Zp, B)
                    if damping > 0.0:
                        # no direction damped where the QR proves σ_min >= ε (σ_max <= ||B||_F)
                        ok = False
                        if max(n_eq, p) <= 7:
                            ok, r = _qr_factor(B, rank_tol, band * max(1.0, _frobenius(B)),
                                               _rest(S, w2), SI, FV, fs, FU, FN)
                        if not ok:
                            r, part = _svd_factor(B, rank_tol, damping, band, _rest(S, w2), FV,
                                                  fs, FU, FN)
                            withheld = max(withheld, part)
                    else:
                        r = _min_norm_factor_at(fns, (B, rank_tol, _rest(S, w2), SI, FV, fs, FU,
                                                      FN))
                    _mv(Ae, xp, rb)
                    for a in range(n_eq):
                        rb[a] = be[a] - rb[a]
                    _factor_solve(FV[:, :r], fs[:r], FU[:r], rb, _rest(S, w2), y)
                    _mv(Zp, y, x_try)
                    for j in range(n):
                        x_try[j] = xp[j] + x_try[j]
                    if _feasible(C, clo, chi, mc, x_try, feas_tol):
                        _copy(x[:], x_try)
                        q = p - r
                        if q:
                            Znew = _mat(S, w2, n, q)
                            _mm(Zp, FN[:, :q], Znew)
                            _copy2(Z[:, :q], Znew)
                        sp[k, i + 1] = q
                        _orthogonalise(x_try, Z, q, xp, _rest(S, w2))
                        continue
                elif n_eq == 0:
                    ax = _vec(S, w, n_in)
                    _mv(Ai, x, ax)
                    sat = True
                    for a in range(n_in):
                        tol = feas_tol * (1.0 + abs(ax[a]))
                        if ax[a] < li[a] - tol or ax[a] > ui[a] + tol:
                            sat = False
                    if sat:
                        for a in range(n_in):
                            _copy(C[mc + a], Ai[a])
                            clo[mc + a] = li[a]
                            chi[mc + a] = ui[a]
                        smc[k, i + 1] = mc + n_in
                        continue
                yq = _vec(S, w, p)
                w += p
                xn = _vec(S, w, n)
                w += n
                ax = _vec(S, w, n_in)
                w += n_in
                own = _vec(SI, 0, n_in)
                inh = _vec(SI, n_in, mc)
                viol = _vec(SI, n_in + mc, n_in)
                wi = 2 * n_in + mc
                settled, m_c, part = _level_qp_at(fns, (xp, Z, p, Ae, be, Ai, li, ui, C, clo,
                                                        chi, mc, y, n_in == 0, False, feas_tol,
                                                        relax_tol, rank_tol, damping, band,
                                                        _rest(S, w), _rest(SI, wi), yq, own,
                                                        inh))
                withheld = max(withheld, part)
                if not settled:
                    st = UNSETTLED
                    at = i
                    break
                _mv(Zp, yq, xn)
                for j in range(n):
                    xn[j] = xp[j] + xn[j]
                fin = True
                for j in range(n):
                    if not np.isfinite(xn[j]):
                        fin = False
                if not fin:
                    st = NUMERICAL
                    at = i
                    break
                _copy(x[:], xn)
                # pin equality rows, violated inequality rows and rows with a non-zero
                # multiplier; inherit the satisfied inequality rows
                n_pin = n_eq
                _ifill(viol, 0)
                if n_in:
                    _mv(Ai, xn, ax)
                    for a in range(n_in):
                        d = min(max(ax[a], li[a]), ui[a]) - ax[a]
                        viol[a] = 1 if abs(d) > feas_tol * (1.0 + abs(ax[a])) else 0
                        if viol[a]:
                            n_pin += 1
                for a in range(n_in):
                    if own[a]:
                        n_pin += 1
                for b in range(m_c):
                    if inh[b] >= 0:
                        n_pin += 1
                if n_pin:
                    P = _mat(S, w, n_pin, n)
                    a2 = 0
                    # the order of the reference: the level's pinned rows in row order, then
                    # the strong own rows, then the strong inherited rows
                    ii = 0
                    for a in range(r0, r1):
                        if lo_b[a] == hi_b[a]:
                            _copy(P[a2], A[a])
                            a2 += 1
                        elif np.isfinite(lo_b[a]) or np.isfinite(hi_b[a]):
                            if viol[ii]:
                                _copy(P[a2], A[a])
                                a2 += 1
                            ii += 1
                    for a in range(n_in):
                        if own[a]:
                            _copy(P[a2], Ai[a])
                            a2 += 1
                    for b in range(m_c):
                        if inh[b] >= 0:
                            _copy(P[a2], C[inh[b]])
                            a2 += 1
                    sp[k, i + 1] = _null_update_at(fns, (Z, p, P, rank_tol, xn, xp,
                                                         _rest(S, w + n_pin * n), _rest(SI, wi),
                                                         fns))
                else:
                    _orthogonalise(xn, Z, p, xp, _rest(S, w))
                add = 0
                for a in range(n_in):
                    if not viol[a]:
                        _copy(C[mc + add], Ai[a])
                        clo[mc + add] = li[a]
                        chi[mc + add] = ui[a]
                        add += 1
                smc[k, i + 1] = mc + add
            if st == SOLVED:
                # the minimum-norm finish
                _copy(x_out[:], sx[k, L])
                p = sp[k, L]
                mc = smc[k, L]
                xp = sxp[k, L]
                if p > 0 and _feasible(C, clo, chi, mc, xp, feas_tol):
                    _copy(x_out[:], xp)
                elif p > 0:
                    # the minimum-norm point of the inherited rows (a level QP with no rows of
                    # its own)
                    empty = _mat(S, 0, 0, n)
                    none = _vec(S, 0, 0)
                    guess = _vec(S, 0, p)
                    _zero(guess)
                    y = _vec(S, p, p)
                    own = _vec(SI, 0, 0)
                    inh = _vec(SI, 0, mc)
                    settled, _, _ = _level_qp_at(fns, (xp, sZ[k, L], p, empty, none, empty,
                                                       none, none, C, clo, chi, mc, guess, False,
                                                       True, feas_tol, relax_tol, rank_tol, 0.0,
                                                       0.0, _rest(S, 2 * p), _rest(SI, mc), y,
                                                       own, inh))
                    if settled:
                        _mv(sZ[k, L][:, :p], y, x_out)
                        for j in range(n):
                            x_out[j] = xp[j] + x_out[j]
                    else:
                        st = UNSETTLED
                        at = L
            out[3] += solves
            out[4] += 1
            if st == NEED_REF:
                reached[c] = at
                pending[c] = need
                oc = refmap[f0 + need]
                if oc < 0:  # an offset the caller supplies: say which, and stop
                    out[0] = NEED_REF
                    out[1] = c
                    out[2] = at
                    out[5] = need
                    return
                if not done[oc]:
                    if top > NC:  # a cycle of offsets cannot come from a spec; refuse it
                        out[0] = NUMERICAL
                        out[1] = c
                        return
                    stk[top] = oc
                    top += 1
            elif st == SOLVED:
                reached[c] = L
                done[c] = 1
                out[6 + c] = 1
                top -= 1
            else:
                out[0] = st
                out[1] = c
                out[2] = at
                return
    if M.shape[0] and roots.shape[0] == 1:
        _torque(M, h, tau_max, xs[roots[0]], tq, out)
    if M.shape[0] and tau_max.shape[0] and tq.shape[0] > 2:
        tq[2, 0] = _reference_excess(M, h, tau_max, xs, meta, prm, out)
    if tq.shape[0] > 2 and tq.shape[1] > 1:
        tq[2, 1] = withheld


@njit(cache=True, _nrt=False)
def _reference_excess(M, h, tau_max, xs, meta, prm, out):
    """The largest ``|M x + h|_i / τ_max_i`` over the reference cascades (weight below 1)
    solved this call, 0 if none: above 1, a reference went beyond the real torque limits
    (:class:`~hqp_bench.control.controller.ReferenceUse`)."""
    n = h.shape[0]
    best = 0.0
    for c in range(meta.shape[0]):
        if out[6 + c] == 0 or _ref_weight(prm, meta, c) >= 1.0:
            continue
        x = xs[c]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * x[j]
            r = abs(acc + h[i]) / tau_max[i]
            if r > best:
                best = r
    return best


@njit(cache=True, _nrt=False)
def _torque(M, h, tau_max, x, tq, out):
    """``tq[0] = x``, ``tq[1] = M x + h`` (eq. 6), clipped to ``±τ_max`` if given;
    ``out[0] = NON_FINITE`` if either is not finite (see :func:`run_program`, which calls it;
    the controller calls it too, for a q̈ the program does not form)."""
    n = h.shape[0]
    clip = tau_max.shape[0] > 0
    ok = True
    for i in range(n):
        tq[0, i] = x[i]
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * x[j]
        v = acc + h[i]
        if clip:
            v = min(v, tau_max[i])
            v = max(v, -tau_max[i])
        tq[1, i] = v
        if not (np.isfinite(x[i]) and np.isfinite(v)):
            ok = False
    if not ok:
        out[0] = NON_FINITE
