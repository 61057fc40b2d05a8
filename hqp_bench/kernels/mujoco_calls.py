"""MuJoCo's C functions as the row kernels call them: their declarations (:data:`MUJOCO_CALLS`,
as ``mujoco.h`` has them), one numba intrinsic per function that calls it at its address in
this process (``at``, :data:`hqp_bench.kernels.build.mujoco_at`), :func:`_ptr` (a buffer's
address) and the check of a buffer's columns. :mod:`.mujoco_c` finds the addresses in the
library the bindings load and checks each declaration against the installed header.
"""

from __future__ import annotations

import llvmlite.ir as ir
from numba import njit, types
from numba.core.errors import TypingError
from numba.extending import intrinsic

from hqp_bench.kernels.arena import address_at
from hqp_bench.kernels.build import require_keyed_cache

require_keyed_cache(__name__)  # (cached under the build key: imported through build.load)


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
    "mj_step": ("void", ("const mjModel*", "mjData*")),  # (plant_tick.py, floor.py)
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
            address = address_at(context, builder, sig.args[0], llargs[0], slot, name)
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
_step = _mj("mj_step")


@njit(cache=True, _nrt=False)
def _check_columns(a, nv):
    if a.shape[a.ndim - 1] != nv:
        raise ValueError("a MuJoCo call's buffer has not the model's nv columns")
