"""The scratch arenas of the cascade kernel and the two ways its helpers are declared.

**No allocation.** Every temporary of the kernel (:mod:`.dense`, :mod:`.level_qp`,
:mod:`.cascade`) lives in two scratch arenas the Python side owns
(:class:`hqp_bench.kernels.workspace.Workspace`): ``S`` (float64) and ``SI`` (int64; the kernel's
flags are 0/1 in it). A function carves its temporaries from the front of the arena it is
given, ``_mat(S, w, m, n)`` (``S[w:w + m n]`` as an (m, n) view, after checking that ``S``
reaches that far) or ``_vec(S, w, k)``, and hands the rest, ``_rest(S, used)``, to its callees:
a stack discipline, so the arenas are free again when a function returns (a level's
temporaries live only while the level is solved; the state that lasts is in the snapshot
buffers). What a caller needs filled it passes in (``out`` arguments); what a factorisation
produces goes into buffers of its largest size with the rank returned. A carve that would not
fit raises :class:`~hqp_bench.kernels.workspace.ArenaFull` before anything is written out of
bounds; :meth:`~hqp_bench.kernels.workspace.Workspace.call` grows the arenas and runs the call
again (a call is repeatable: it reads only its inputs and the snapshots it started from, and
writes its results afresh). Buffers that ``np.zeros`` / ``np.eye`` gave before are zeroed
explicitly and every sum is formed in the same order, so the answers are the same to the bit.

With nothing to allocate the kernel needs no reference counting either: every function is
compiled with ``_nrt=False`` (numba's runtime off for that function; nothing process-wide).
That makes an allocation a compile error rather than a slow path, removes the per-view
reference counts (a swap3 transition tick's call 10.4 → 6.3 µs) and the records numba would
otherwise make for each array argument, so a call's NRT allocation count is exactly zero
(``tests/kernels/test_kernel_alloc.py``). Such a function cannot return a view of an argument, which
is why a carve is a numba intrinsic (inlined where it is used) rather than a function.

**Declared helpers** (:func:`_declared`): one compiled specialisation each, compiled by
:func:`hqp_bench.kernels.build.load` in the order they are declared (:data:`SIGNATURES`: the
kernel modules are imported in the order dense, level QP, cascade). **Helpers called by
address** (:func:`_called_at`, :func:`_at`): numba links each function's callees into the
function's own compiled module and optimises and emits the whole again, so every layer of
calls pays again for all the code below it. The heavy helpers (the level QP, the
null-space update, the minimum-norm factors, a cascade's level) are therefore called at an address, built once in
their own libraries; on a first build the level QP and the factors are built in another
process than :func:`~hqp_bench.kernels.cascade.run_program`.
"""

from __future__ import annotations

from numba import njit, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from hqp_bench.kernels.build import require_keyed_cache
from hqp_bench.kernels.workspace import ArenaFull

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

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)

SIGNATURES: dict[str, tuple] = {}  # each declared helper's argument types, in the order declared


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


def address_at(context, builder, table_type, table, slot: int, name: str):
    """The code that loads entry ``slot`` of an address table (an int64 array) and raises
    RuntimeError when it is 0 (the table not filled: :func:`hqp_bench.kernels.build.load`
    fills it): what a call at an address (:func:`_at`, and MuJoCo's functions in
    :mod:`.mujoco_calls`) starts with."""
    arr = context.make_array(table_type)(context, builder, table)
    address = builder.load(cgutils.gep(builder, arr.data, slot))
    with cgutils.if_unlikely(builder, cgutils.is_null(builder, address)):
        context.call_conv.return_user_exc(
            builder, RuntimeError, (f"no address for {name}: the kernel is called through "
                                    "hqp_bench.kernels.build, which fills them",))
    return address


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
            address = address_at(context, builder, sig.args[0], llargs[0], slot, name)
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
