"""The compiled real-time core of the cascade: loading it, its workspace, and one cascade solve.

``HierarchicalQP(n, core="compiled")`` (the default) and :class:`~hqp_bench.transition.solver.
CascadeSolver` call :func:`CompiledCore.run` once per cascade (and once more per offset
cascade it turns out to need); the kernel itself is in :mod:`hqp_bench.kernels.cascade`
(numba, ``@njit(cache=True)``). ``core="reference"`` is the numpy cascade of
:mod:`hqp_bench.qp.hqp`, which is also what a cascade the kernel cannot settle falls back to.

A kernel call allocates nothing: its temporaries are carved from the two scratch arenas of
:class:`Workspace` (sized by :func:`scratch_size`, grown and the call repeated when the kernel
raises :class:`ArenaFull`), and the kernel is compiled without numba's runtime (``_nrt=False``).

Compilation: numba compiles the kernel on first use and caches the machine code next to the
module (``__pycache__``); when that directory is not writable (an installed package), the cache
goes to ``$NUMBA_CACHE_DIR`` or, unset, ``~/.cache/hqp-bench/numba``. :func:`load` reports the
seconds it took (``compile_s``): seconds on the first run after install, ~0.1 s from the cache.
On a first build, a child process builds part of the kernel into the same cache on a second
core meanwhile (:func:`_start_helper_build`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hqp_bench.machine import usable_cpus

CORES = ("compiled", "reference")

# The compiled kernel's status codes (SOLVED / INFEASIBLE / NUMERICAL equal HQPStatus values);
# the kernel module reads them from here as compile-time constants.
SOLVED = 0
INFEASIBLE = 2
NUMERICAL = 3
NEED_REF = 10  # a blended level needs its offset cascade's solution first
UNSETTLED = 11  # a level the kernel's active-set step cannot settle: the QP backend decides
BAD_ROWS = 12  # run_program: a written row not finite, a bound NaN, unreachable or lower > upper
NON_FINITE = 13  # run_program solved the tick, but its q̈ or τ is not finite

# The columns of run_program's ``meta`` table, one row per cascade (compile-time constants of
# the kernel too, like the status codes); :func:`meta_row` fills one row by name.
META_FIRST_ROW = 0  # its first row in the program's row buffer
META_ROWS = 1  # its rows, all levels
META_FIRST_LEVEL = 2  # its first column of ``lv``
META_LEVELS = 3  # its levels
META_FIRST_REF = 4  # its first row of ``refx``
META_REFS = 5  # its offset cascades
META_FIRST_RMAP = 6  # its first row of ``rmap``
META_HARD_ROWS = 7  # the hard rows (the same for every cascade of a program)
META_HARD_START = 8  # the hard rows' first row in the row buffer
META_SLOT = 9  # its snapshot slot
META_START_SLOT = 10  # start from this slot's snapshot (-1: the hard rows; -2: the longest
#                       prefix solved in this call)
META_START_LEVEL = 11  # ... that snapshot's level
META_FIRST_TO_SOLVE = 12  # the first level to solve
META_WEIGHT_SLOT = 13  # the prm slot of its reference weight (-1: not a reference)
META_COLUMNS = 14


def meta_row(first_row: int, rows: int, first_level: int, levels: int, first_ref: int,
             refs: int, first_rmap: int, hard_rows: int, hard_start: int, slot: int,
             start_slot: int = -2, start_level: int = 0, first_to_solve: int = 0,
             weight_slot: int = -1) -> list[int]:
    """One row of ``meta`` (columns ``META_*``, in their order)."""
    return [first_row, rows, first_level, levels, first_ref, refs, first_rmap, hard_rows,
            hard_start, slot, start_slot, start_level, first_to_solve, weight_slot]


# The first slots of run_program's ``prm`` (compile-time constants of the kernel too); the β
# values and reference weights the rows and cascades index follow from PRM_HEADER on.
PRM_RANK_TOL = 0
PRM_FEAS_TOL = 1
PRM_RELAX_TOL = 2
PRM_DAMPING = 3  # λ_max² of the reference cascades' damping (0: exact references)
PRM_BAND = 4  # the damping's band ε / max(1, σ_max) (hqp_bench.qp.damping)
PRM_HEADER = 5

# The trajectory kinds the compiled row assembly evaluates itself (``Trajectory.kernel_form``);
# a task hands any other kind's samples over in its reference buffer (``REF_GIVEN``).
REF_GIVEN = -1
REF_HOLD = 0
REF_QUINTIC = 1
REF_ELLIPSE = 2


class ArenaFull(Exception):
    """Raised by the kernel when a call needs more scratch than its :class:`Workspace`
    holds (before anything is written out of bounds); the workspace grows and the call is
    repeated (:meth:`Workspace.call`). Never seen by a caller of the solver."""

_kernel = None  # the module hqp_bench.kernels.cascade once loaded
_rows = None  # the module hqp_bench.kernels.rows once loaded
_load_error: str | None = None
compile_s: float | None = None  # wall seconds the first load (compile or cache load) took
compiled_now = False  # True when that load compiled (numba's cache missed)


class CoreUnavailable(RuntimeError):
    """The compiled core cannot be built or loaded (the message names the cause)."""


def _cache_dir_ok(package_dir: Path | None = None) -> None:
    """Point numba's cache at a writable directory when the package's own is not."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = (package_dir or Path(__file__).resolve().parent) / "__pycache__"
    try:
        here.mkdir(exist_ok=True)
        probe = here / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return
    except OSError:
        pass
    fallback = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hqp-bench" / "numba"
    fallback.mkdir(parents=True, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(fallback)


def load():
    """The compiled kernel module, compiled (or loaded from numba's cache) on first call.

    Raises :class:`CoreUnavailable` with a one-line cause when numba is missing or the
    kernel does not build; ``core="reference"`` does not need it.
    """
    global _kernel, _rows, _load_error, compile_s
    if _kernel is not None:
        return _kernel
    if _load_error is not None:
        raise CoreUnavailable(_load_error)
    t0 = time.perf_counter()
    try:
        _cache_dir_ok()
        with _build_options():
            from numba import typeof

            from hqp_bench.kernels import cascade as K
            from hqp_bench.kernels import rows as RK

            for module in (K, RK):
                if module.BUILD_OPTIONS != BUILD_OPTIONS:
                    raise RuntimeError(f"{module.__name__}.BUILD_OPTIONS is "
                                       f"{module.BUILD_OPTIONS!r}, hqp_bench.kernels.build builds with "
                                       f"{BUILD_OPTIONS!r}: edit the kernel module to match")
            check_sources(RK)
            _set_mujoco_addresses(RK)  # before the row functions' warm-up calls MuJoCo
            order = list(K.SIGNATURES)
            # a build is said before its wait, not only after it (the "compiled" line below)
            announced = _cache_incomplete([getattr(K, f) for f in (*order, "run_program")]
                                          + [getattr(RK, f) for f in ROWS_IN_HELPER])
            if announced:
                _announce_build()
            _compile_declared(K, order[:1])
            # a miss there: the kernel files changed (or the cache is new), a build follows
            building = bool(sum(getattr(K, order[0]).stats.cache_misses.values()))
            if building and not announced:
                _announce_build()
            helper = _start_helper_build() if building else None
            try:
                # run_program calls the heavy helpers by address: it needs neither their code
                # nor their types, and builds here while the helper process builds them
                _compile_declared(K, [f for f in order[1:] if f not in HELPER_BUILDS])
                ws, program = _program_call()
                K.run_program.compile(tuple(typeof(a) for a in (*program, ws.scratch, ws.iscratch,
                                                                 _helper_at)))
                _warm_up_rows(RK, in_helper=False)
                # the program's τ on its own, for a tick whose q̈ the program does not form
                K._torque(np.eye(2), np.zeros(2), np.ones(2), np.zeros(2), np.zeros((2, 2)),
                          np.zeros(1, dtype=np.int64))
            finally:
                _finish_helper_build(helper)
            # from the cache the helper filled, or built here (one CPU, or the helper failed)
            _compile_declared(K, [f for f in order if f in HELPER_BUILDS])
            _warm_up_rows(RK, in_helper=True)
            _set_helper_addresses(K)
            ws.call(K.run_program, *program)
    except Exception as exc:  # noqa: BLE001 - any build/load failure is reported, in one line
        _load_error = _unavailable(exc)
        raise CoreUnavailable(_load_error) from exc
    compile_s = time.perf_counter() - t0
    _kernel, _rows = K, RK
    global compiled_now
    # any function built rather than loaded (a cache left half-filled rebuilds only a part)
    compiled_now = any(sum(f.stats.cache_misses.values()) for f in _kernel_functions((K, RK)))
    if compiled_now:  # a build, not a cache load: say what the wait was
        print(f"hqp-bench: compiled the HQP core in {compile_s:.1f} s (numba; cached in "
              f"{K.run_program.stats.cache_path} for later runs)", file=sys.stderr)
    return K


def _kernel_functions(modules):
    """The numba functions defined in the kernel ``modules`` (not the ones they import)."""
    return [f for module in modules for f in vars(module).values()
            if hasattr(f, "stats") and getattr(f, "py_func", None) is not None
            and f.py_func.__module__ == module.__name__]


def _cache_incomplete(functions) -> bool:
    """Whether numba's cache lacks, or holds stale, code of one of ``functions`` (kernel
    functions that :func:`load` compiles; not the ones only some runs use): then a build
    follows. Read from the cache's index files before anything is compiled (numba's own index
    reader, a few ms; False when it cannot tell)."""
    try:
        return any(not f._cache._cache_file._load_index() for f in functions)
    except Exception:  # noqa: BLE001 - numba's internals moved: the first miss says it instead
        return False


def _announce_build() -> None:
    """The line a first build prints before it starts (its end prints the seconds it took)."""
    print("hqp-bench: compiling the HQP core (numba, once after an install or an update of its "
          "code; 14-22 s on a 2-core VM, longer on one core or a loaded host) ...",
          file=sys.stderr, flush=True)


# What the kernel is built with (see _build_options). numba's cache is keyed on the kernel
# files, not on this one: the kernel modules carry this value as their BUILD_OPTIONS, so that
# changing it here without editing them is refused at load (a stale cache would be loaded).
BUILD_OPTIONS = "loop_vectorize=0 internal_opt=1"


@contextmanager
def _build_options():
    """The options the kernel is built with (:data:`BUILD_OPTIONS`), for the build only.

    * **LLVM's loop vectorizer off** (numba leaves the SLP vectorizer off already). The
      kernel's loops run over rows of a few to a few dozen entries, where the vectorized code is
      slower: measured (one sitting, replayed kernel calls, kernels built into fresh caches) 6.3
      → 5.9 µs on a swap3 transition tick, 14.0 → 12.8 µs on an obstacle tick, 4.0 → 3.8 µs on
      a singularity tick, with the same results (LLVM does not reassociate floating-point sums
      without fast-math).
    * **The kernel's internal functions optimised once**, in the entry that links them
      (:func:`_optimise_in_entry`).

    The vectorizer is set through the environment (``NUMBA_LOOP_VECTORIZE=0``) and numba's
    ``reload_config``, because numba re-reads its whole configuration from the environment
    whenever a ``NUMBA_*`` variable changes (``_cache_dir_ok`` may set ``NUMBA_CACHE_DIR``);
    everything is restored after, also on failure. Only what numba compiles meanwhile is
    affected: the kernel, unless another thread compiles numba code in those seconds; a load
    from the cache compiles nothing."""
    from numba.core import config, event

    saved_env = os.environ.get("NUMBA_LOOP_VECTORIZE")
    os.environ["NUMBA_LOOP_VECTORIZE"] = "0"
    config.reload_config()
    try:
        with event.install_listener("numba:compile", _optimise_in_entry(config)):
            yield
    finally:
        if saved_env is None:
            os.environ.pop("NUMBA_LOOP_VECTORIZE", None)
        else:
            os.environ["NUMBA_LOOP_VECTORIZE"] = saved_env
        config.reload_config()


KERNEL_MODULES = ("hqp_bench.kernels.cascade", "hqp_bench.kernels.rows")
INTERNAL_OPT = 1  # the LLVM level of a kernel function only the kernel calls


def _optimise_in_entry(config):
    """A numba compile-event listener: while a kernel function that only the kernel calls is
    compiled (its name starts with ``_``) and that is linked into its callers (not called by
    address, ``cascade.CALLED_AT``), numba's optimisation level is
    :data:`INTERNAL_OPT`; while anything else is, the level numba started with.

    numba links such a function's code into the module of every entry that calls it and runs
    the full optimisation over that whole module, inlining included; the function's own
    machine code is never run (nothing calls it from Python). Its own full optimisation was
    therefore repeated work, done again at every layer. Level 1 rather than 0: numba will not
    cache level-0 code of these functions (a dynamic global that only optimisation removes),
    and they would be rebuilt at every import. numba reads the level each time it builds a
    library's pass managers; were that to change, the kernel would simply be built at the
    level numba started with, as before. The build options are recorded in the kernel files
    (:data:`BUILD_OPTIONS`)."""
    from numba.core import event

    base = config.OPT
    internal = config._OptLevel(min(INTERNAL_OPT, int(base)))

    class Listener(event.Listener):
        def __init__(self) -> None:
            self.saved: list = []

        def on_start(self, ev) -> None:
            f = ev.data["dispatcher"].py_func
            self.saved.append(config.OPT)
            kernel_internal = (f.__module__ in KERNEL_MODULES and f.__name__.startswith("_")
                               and f.__name__ not in f.__globals__.get("CALLED_AT", ()))
            config.OPT = internal if kernel_internal else base

        def on_end(self, ev) -> None:
            config.OPT = self.saved.pop()

    return Listener()


def _unavailable(exc: Exception) -> str:
    """The one line that says why the compiled core cannot be used."""
    cause = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return (f"compiled HQP core unavailable ({type(exc).__name__}: {cause}); "
            f"use core='reference' (controller.core: reference)")


def _program_call() -> tuple[Workspace, tuple]:
    """A workspace and the tables of one ``run_program`` call (:meth:`Workspace.call` adds the
    arenas and the helper addresses) of a one-cascade, one-level tick, in the layout a
    :class:`~hqp_bench.transition.program.TickProgram` builds: rows 0-1 the level's block, 2-3
    the hard rows, 4-5 the cascade's own. Their types are those of every tick's call:
    :func:`load` compiles that specialisation for them, then runs the call."""
    i8 = np.int64
    rows = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    fb = np.zeros((5, 6))
    fb[0, :4] = [0.5, -np.inf, -1.0, -1.0]
    fb[1, :4] = [0.5, 0.2, 1.0, 1.0]
    lv = np.array([[0, 2], [-1, -1], [0, 0], [0, 0]], dtype=i8)
    rmap = np.array([[0, 3], [1, 3]], dtype=i8)  # β slot 3 holds 1
    meta = np.array([meta_row(first_row=4, rows=2, first_level=0, levels=1, first_ref=0, refs=0,
                              first_rmap=0, hard_rows=2, hard_start=2, slot=0)], dtype=i8)
    ws = Workspace(2)
    ws.ensure(1, 1, 4)
    return ws, (rows, fb, lv, rmap, np.zeros((0, 3)), np.zeros((1, 2)), meta,
                np.ones((1, 1), dtype=i8), np.zeros(0, dtype=i8), np.zeros(1, dtype=i8),
                ws.sX, ws.sZ, ws.sI, ws.sC, ws.sCb,
                np.array([1e-9, 1e-7, 1e-9, 1.0, 0.0, 0.0, 0.0]), np.zeros(7, dtype=i8),
                np.eye(2), np.zeros(2), np.ones(2), np.zeros((2, 2)))

# run_program's τ_max of a call without torque limits, and its dynamics arguments (M, h, τ_max,
# q̈/τ out) of a call that has none: the hard rows come as written, no τ is formed
NO_LIMITS = np.zeros(0)
NO_DYNAMICS = (np.zeros((0, 0)), np.zeros(0), NO_LIMITS, np.zeros((2, 0)))


# What the helper process of a first build builds (with the small helpers they call, which
# both processes build): the level QP and the minimum-norm factors, which run_program and the
# null-space update call by address (cascade.CALLED_AT), the functions only they call,
# and the row functions of ROWS_IN_HELPER; meanwhile this process builds run_program, the
# null-space update and the other row functions. The two parts end close together (empty
# caches, a quiet host: the first build 13.6-13.7 s; see ROWS_IN_HELPER).
HELPER_BUILDS = ("_jacobi", "_qr_factor", "_svd_factor", "_min_norm_factor", "_lstsq",
                 "_lu_solve", "_polish", "_level_qp")

_helper_at = np.zeros(3, dtype=np.int64)  # this process's addresses of CALLED_AT, in its order
# this process's addresses of MuJoCo's C functions that the row kernel calls
# (rows.MUJOCO_CALLS, in its order; room for 16), filled in place by load
# (hqp_bench.kernels.mujoco_c.addresses), so that every holder of the array sees them
mujoco_at = np.zeros(16, dtype=np.int64)


def _set_mujoco_addresses(RK) -> None:
    """Fill :data:`mujoco_at` with the addresses of ``RK.MUJOCO_CALLS`` in this process."""
    from hqp_bench.kernels import mujoco_c

    if len(RK.MUJOCO_CALLS) > mujoco_at.shape[0]:
        raise RuntimeError(f"the row kernel calls {len(RK.MUJOCO_CALLS)} MuJoCo functions, "
                           f"core.mujoco_at holds {mujoco_at.shape[0]}")
    if not mujoco_at[:len(RK.MUJOCO_CALLS)].all():
        mujoco_at[:len(RK.MUJOCO_CALLS)] = mujoco_c.addresses(RK.MUJOCO_CALLS)


def _set_helper_addresses(K) -> None:
    """Fill :data:`_helper_at`, the table ``run_program`` calls the helpers of
    ``cascade.CALLED_AT`` through, with the addresses of their code in this process
    (compiled or loaded from the cache)."""
    if len(K.CALLED_AT) != _helper_at.shape[0]:
        raise RuntimeError(f"the kernel calls {len(K.CALLED_AT)} helpers by address, "
                           f"core._helper_at holds {_helper_at.shape[0]}")
    for i, name in enumerate(K.CALLED_AT):
        cres = getattr(K, name).overloads[K.SIGNATURES[name]]
        if cres.signature.return_type != K.CALLED_AT[name]:  # what its callers were built for
            raise RuntimeError(f"{name} returns {cres.signature.return_type}, declared "
                               f"{K.CALLED_AT[name]}")
        _helper_at[i] = cres.library.get_pointer_to_function(cres.fndesc.mangled_name)
        if not _helper_at[i]:
            raise RuntimeError(f"{name}'s compiled code does not define its own symbol")


def _compile_declared(K, names) -> None:
    """Compile (or load from the cache) the kernel's declared helpers ``names``, each with its
    declared signature (``cascade.SIGNATURES``), in the order given; then no call
    compiles another specialisation of them. A helper that a function built before it had
    compiled for its own argument types (the order broken) is refused."""
    for name in names:
        dispatcher = getattr(K, name)
        args = K.SIGNATURES[name]
        dispatcher.compile(K.CALLED_AT[name](*args) if name in K.CALLED_AT else args)
        dispatcher.disable_compile()
        if len(dispatcher.overloads) != 1:
            raise RuntimeError(f"{name} was compiled for {len(dispatcher.overloads)} signatures: "
                               "a kernel function that calls it was built before it (the "
                               "order of cascade.py, build.HELPER_BUILDS)")


def _start_helper_build() -> subprocess.Popen | None:
    """On a first build, given a second CPU: a child process that builds the heavy helpers
    (:data:`HELPER_BUILDS`) into the same cache meanwhile (:func:`_build_in_helper`). The child
    imports this very package (its folder first on the path) with this environment (the cache
    folder, the build options). None when it cannot start; nothing depends on it."""
    if usable_cpus() < 2:
        return None
    root = str(Path(__file__).resolve().parents[2])
    code = (f"import sys; sys.path.insert(0, {root!r}); "
            "from hqp_bench.kernels import build; build._build_in_helper()")
    try:
        return subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ),
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None


def _finish_helper_build(proc: subprocess.Popen | None, timeout: float = 600.0) -> None:
    """Wait for the helper of :func:`_start_helper_build`; stopped if the wait fails or ends
    early. How it ended does not matter: :func:`load` then loads from the cache what it built
    and builds the rest (and reports any failure itself)."""
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _build_in_helper() -> None:
    """The helper's work, with the kernel's build options, into the cache: the declared helpers
    up to the last of :data:`HELPER_BUILDS`, in the kernel file's order, and the row functions
    of :data:`ROWS_IN_HELPER`."""
    _cache_dir_ok()
    with _build_options():
        from hqp_bench.kernels import cascade as K
        from hqp_bench.kernels import rows as RK

        _compile_declared(K, _helper_names(K))
        _set_mujoco_addresses(RK)
        _warm_up_rows(RK, in_helper=True)


def _helper_names(K) -> list[str]:
    """What the helper process compiles: the declared helpers up to the last of
    :data:`HELPER_BUILDS`, in the kernel file's order."""
    order = list(K.SIGNATURES)
    return order[:max(order.index(f) for f in HELPER_BUILDS) + 1]


def check_sources(RK) -> None:
    """Raise if a function of another module that the row kernel compiles
    (``RK.COMPILED_SOURCES``: name in :mod:`hqp_bench.trajectory` -> SHA-1 of its source)
    changed since the kernel file recorded it (numba would load the old machine code from
    its cache)."""
    import hashlib
    import inspect

    from hqp_bench import trajectory

    for name, recorded in RK.COMPILED_SOURCES.items():
        try:
            source = inspect.getsource(getattr(trajectory, name))
        except OSError:  # no source to read (a frozen install): nothing can have been edited
            return
        sha1 = hashlib.sha1(source.encode()).hexdigest()
        if sha1 != recorded:
            raise RuntimeError(f"hqp_bench.trajectory.{name} changed: set its hash in "
                               f"{RK.__name__}.COMPILED_SOURCES to {sha1!r} so that the kernel "
                               "is rebuilt with it")


def rows_kernel():
    """The compiled row assembly (:mod:`hqp_bench.kernels.rows`), loaded with the core."""
    if _rows is None:
        load()
    return _rows


# the row kernel's entries the helper process builds: with them its part and this process's
# are about as long (complete_q, 0.7 s of build, moved to this process: a first build of
# 14.0-14.3 s became 13.6-13.7 s)
ROWS_IN_HELPER = ("frame_bounds", "joint_bounds", "pair_row", "split_rows", "manipulability",
                  "site_diagnostics")

# the model the row functions that call MuJoCo are built and run on at load: two hinges and
# a site on the second body (body 2)
_WARM_UP_MODEL = """<mujoco><worldbody><body><joint axis="0 0 1"/><geom size="0.1"/>
<body pos="0 0 0.5"><joint axis="0 1 0"/><geom size="0.1"/><site name="s" pos="0.1 0 0"/>
</body></body></worldbody></mujoco>"""


def _warm_up_rows(RK, in_helper: bool | None = None) -> None:
    """Compile (or load) the row assembly functions on tiny inputs: those of
    :data:`ROWS_IN_HELPER` (``in_helper`` True), the others (False), or all (None)."""
    import mujoco

    from hqp_bench.kernels.mujoco_c import handles

    model = mujoco.MjModel.from_xml_string(_WARM_UP_MODEL)
    data = mujoco.MjData(model)
    hd = handles(model, data)
    n = model.nv
    A, jd, qd = np.zeros((6, n)), np.zeros((6, n)), np.zeros(n)
    lo, hi, e = np.zeros(6), np.zeros(6), np.zeros(6)
    g = np.zeros(1, dtype=np.int64)
    z, z3 = np.zeros(1), np.zeros(3)
    M, h = np.eye(n), np.zeros(n)
    calls = {
        "frame_bounds": lambda: RK.frame_bounds(mujoco_at, hd, 0, 2, A, jd, qd, data.site_xpos[0],
                                                np.eye(3), np.eye(3), z3, REF_HOLD, 0.0, 0.0, z,
                                                0.0, np.zeros((3, 3)), np.zeros((2, 6)), lo, hi, e),
        "robot_update": lambda: RK.robot_update(mujoco_at, hd, qd, qd, data.qpos, data.qvel, M.copy(),
                                                h.copy(), data.qfrc_bias, data.qfrc_passive),
        "site_diagnostics": lambda: RK.site_diagnostics(mujoco_at, hd, 0, 0, data.site_xmat[0],
                                                        np.zeros((1, 4)), A.copy(),
                                                        np.zeros((6, 6))),
        "pair_row": lambda: RK.pair_row(mujoco_at, hd, 2, np.arange(6.0), np.zeros(3),
                                        np.ones(3), np.zeros((3, n)), np.zeros((3, n)), qd,
                                        np.zeros(n)),
        "close_pairs": lambda: RK.close_pairs(
            mujoco_at, hd, np.ones(1, dtype=np.int64), np.zeros(1, dtype=np.int64),
            model.geom_type, 2, 3, model.geom_size, data.geom_xpos, data.geom_xmat,
            model.geom_rbound, 1e-6, np.zeros((1, 1)), np.zeros(1, dtype=np.int64), 1.0, 1.0,
            1, np.zeros(1), np.zeros((1, 6))),
        "joint_bounds": lambda: RK.joint_bounds(qd, qd, np.zeros(1, dtype=np.int64), z,
                                                REF_HOLD, 0.0, 0.0, z, 0.0, np.zeros((3, 1)),
                                                np.zeros((2, 1)), np.zeros((1, n)), lo[:1],
                                                hi[:1], e[:1]),
        "manipulability": lambda: RK.manipulability(A, np.zeros((6, 6))),
        "joint_depths": lambda: RK.joint_depths(qd, qd, qd, 1.0, qd.copy()),
        "complete_q": lambda: RK.complete_q(A[:2], np.arange(n, dtype=np.int64),
                                            np.zeros((0, 0)), M.copy(), np.zeros((2, n + 1))),
        "split_rows": lambda: RK.split_rows(M, A[:2], lo[:2], hi[:2], np.zeros((2, n)), lo[2:4],
                                            hi[2:4]),
    }
    for name, call in calls.items():
        if in_helper is None or (name in ROWS_IN_HELPER) == in_helper:
            call()


def hard_rows(A: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's hard rows: ``A`` (contiguous) and its bounds as one (2, m) array."""
    return np.ascontiguousarray(A, dtype=np.float64), np.array([lower, upper], dtype=np.float64)


def scratch_size(n: int, rows: int, cascades: int) -> tuple[int, int]:
    """Floats and ints of kernel scratch that a tick of ``n`` variables, at most ``rows`` rows
    in a cascade (its levels' and the hard ones: a bound on a level's rows and on the rows it
    inherits) and ``cascades`` cascades needs. The largest user is the level QP's KKT system
    of at most ``N = n + 3 rows`` unknowns (y, a slack per own row, a multiplier per own and
    per inherited row), held with its LU copy and, when singular, the SVD of least squares;
    the kernel checks every carve against the arena's end, so a bound too small costs one
    repeated call (:meth:`Workspace.call`), never a wrong write."""
    N = n + 3 * rows
    return 6 * N * N + 24 * N + 8 * n * n + 256, 8 * N + 4 * cascades + 64


class Workspace:
    """Preallocated buffers of the cascades of one tick: the snapshot buffers (grown, keeping
    their contents, when a tick needs more cascades, levels or inherited rows than seen
    before) and the kernel's two scratch arenas, which hold every temporary of a kernel call
    so that a call allocates nothing:

    * ``scratch`` (float64, 1-D): matrices and vectors of the call, carved stack-wise;
    * ``iscratch`` (int64, 1-D): indices, pivots and 0/1 flags likewise.

    Their size comes from the problem's dimensions (:func:`scratch_size`); a call that needs
    more raises :class:`ArenaFull` inside the kernel, and :meth:`call` doubles the arenas and
    repeats it (``grown`` counts those)."""

    def __init__(self, n: int, cascades: int = 4, levels: int = 8, rows: int = 64) -> None:
        self.n = n
        self.K = self.L = self.R = 0
        self.info = np.zeros(4, dtype=np.int64)
        self.scratch = np.zeros(0)
        self.iscratch = np.zeros(0, dtype=np.int64)
        self.grown = 0
        self._alloc(cascades, levels, rows)

    def _size_scratch(self) -> None:
        nf, ni = scratch_size(self.n, self.R, self.K)
        if nf > self.scratch.shape[0]:
            self.scratch = np.zeros(nf)
        if ni > self.iscratch.shape[0]:
            self.iscratch = np.zeros(ni, dtype=np.int64)

    def call(self, entry, *args) -> None:
        """``entry(*args, scratch, iscratch, addresses)`` (the kernel's ``run_program``;
        the addresses of the helpers it calls, :func:`_set_helper_addresses`), repeated with
        doubled arenas while the kernel says they are too small."""
        while True:
            try:
                entry(*args, self.scratch, self.iscratch, _helper_at)
                return
            except ArenaFull:  # (which arena ran out is not said: both grow)
                self.scratch = np.zeros(max(2 * self.scratch.shape[0], 1024))
                self.iscratch = np.zeros(max(2 * self.iscratch.shape[0], 256), dtype=np.int64)
                self.grown += 1

    def _alloc(self, K: int, L: int, R: int) -> None:
        n = self.n
        sX = np.zeros((2, K, L + 1, n))
        sZ = np.zeros((K, L + 1, n, n))
        sI = np.zeros((2, K, L + 1), dtype=np.int64)
        sC = np.zeros((K, R, n))
        sCb = np.zeros((2, K, R))
        if self.K:
            k, l, r = self.K, self.L, self.R
            sX[:, :k, :l + 1] = self.sX
            sZ[:k, :l + 1] = self.sZ
            sI[:, :k, :l + 1] = self.sI
            sC[:k, :r] = self.sC
            sCb[:, :k, :r] = self.sCb
        self.sX, self.sZ, self.sI, self.sC, self.sCb = sX, sZ, sI, sC, sCb
        self.K, self.L, self.R = K, L, R
        self._size_scratch()

    def ensure(self, cascades: int, levels: int, rows: int) -> None:
        """Room for this many cascades, levels per cascade and inherited rows per cascade."""
        if cascades > self.K or levels > self.L or rows > self.R:
            self._alloc(max(cascades, self.K), max(levels, self.L), max(rows, self.R))

    def run(self, K, c: "Cascade", src_k: int, src_j: int, j0: int, prm: np.ndarray) -> np.ndarray:
        """One kernel call for cascade ``c``, a one-cascade program of ``run_program`` started
        from snapshot (``src_k``, ``src_j``) at level ``j0`` (``src_k`` −1: from the hard rows),
        its own buffers kept across resumes; returns (status, level, offset needed, level
        solves)."""
        L, R = c.L, c.rows.shape[0]  # inherited rows: at most its own and the hard ones
        if c.k >= self.K or L > self.L or R > self.R:
            self._alloc(max(c.k + 1, self.K + (c.k >= self.K) * self.K),
                        max(L, self.L), max(R, self.R, 2 * self.R if R > self.R else 0))
        meta = c.meta
        meta[0, META_START_SLOT] = src_k
        meta[0, META_START_LEVEL] = src_j
        meta[0, META_FIRST_TO_SOLVE] = j0
        c.prm[:PRM_HEADER] = prm[:PRM_HEADER]
        rmap, pref, refmap, roots = _one_cascade_tables(c.M, c.refs_x.shape[0])
        self.call(K.run_program, c.rows, c.fb, c.lvl, rmap, c.refs_x, c.xs, meta, pref, refmap,
                  roots, self.sX, self.sZ, self.sI, self.sC, self.sCb, c.prm, c.out,
                  *NO_DYNAMICS[:3], c.tq)
        info = self.info
        out = c.out
        info[0] = out[0]
        info[1] = out[2]
        info[2] = out[5]
        info[3] = out[3]
        return info


_EMPTY_HARD: dict[int, tuple[np.ndarray, np.ndarray]] = {}
_LAYOUTS: dict[tuple, np.ndarray] = {}
_ONE_CASCADE: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}


def _one_cascade_tables(M: int, R: int) -> tuple[np.ndarray, ...]:
    """The tables ``run_program`` reads for one cascade of ``M`` rows and ``R`` offsets, none
    of them in the program (the caller supplies them): every row its own source with its own
    β (``prm[PRM_HEADER + i]``). Shared and never written (the kernel only reads them)."""
    hit = _ONE_CASCADE.get((M, R))
    if hit is None:
        if len(_ONE_CASCADE) >= 4096:
            _ONE_CASCADE.clear()
        rmap = np.empty((M, 2), dtype=np.int64)
        rmap[:, 0] = np.arange(M)
        rmap[:, 1] = PRM_HEADER + np.arange(M)
        hit = _ONE_CASCADE[(M, R)] = (rmap, np.zeros((1, 1), dtype=np.int64),
                                      np.full(R, -1, dtype=np.int64),
                                      np.zeros(1, dtype=np.int64))
        for a in hit:
            a.flags.writeable = False
    return hit


def _layout(sizes: tuple[int, ...], ref_ids: tuple[int, ...] | None) -> np.ndarray:
    """A fresh ``lvl`` array (see ``run_program``'s ``lv``) for levels of these row counts
    blended towards these offsets: copied from a template built once per structure (a stack
    keeps its structure over many ticks; only β and the rows change)."""
    key = (sizes, ref_ids)
    lvl = _LAYOUTS.get(key)
    if lvl is None:
        if len(_LAYOUTS) >= 4096:  # bounded: structures seen long ago are rebuilt if needed
            _LAYOUTS.clear()
        L = len(sizes)
        lvl = np.zeros((4, L + 1), dtype=np.int64)
        if L:
            np.cumsum(sizes, out=lvl[0, 1:])
        lvl[1] = -1
        if ref_ids is not None:
            lvl[1, :L] = ref_ids
        _LAYOUTS[key] = lvl
    return lvl.copy()


class Cascade:
    """One cascade as the one-cascade program ``run_program`` reads (see
    :meth:`Workspace.run`): ``rows`` its levels' rows stacked, then the hard rows; ``fb`` their
    lower and upper bounds, the rows' β and (written) the bounds used; ``prm`` the header
    (tolerances, damping), each row's β and the cascade's reference weight (``weight`` < 1: the
    kernel widens its two-sided hard rows by ``1 / weight`` and damps it, see ``run_program``);
    ``refs_x`` the offsets' solutions; ``x`` the answer."""

    __slots__ = ("rows", "fb", "lvl", "refs_x", "meta", "prm", "xs", "out", "k", "L", "M", "x",
                 "tq")

    def __init__(self, levels, hard: tuple[np.ndarray, np.ndarray], n: int, betas, ref_ids,
                 n_refs: int, k: int, weight: float = 1.0) -> None:
        HA, hb = hard
        sizes = tuple([lvl.A.shape[0] for lvl in levels])
        M, mh, L = sum(sizes), HA.shape[0], len(sizes)
        rows = np.empty((M + mh, n))
        fb = np.empty((5, M + mh))
        if L:
            np.concatenate([lvl.A for lvl in levels], out=rows[:M])
            np.concatenate([lvl.lower for lvl in levels], out=fb[0, :M])
            np.concatenate([lvl.upper for lvl in levels], out=fb[1, :M])
        rows[M:] = HA
        fb[:2, M:] = hb
        prm = np.empty(PRM_HEADER + M + 1)
        prm[PRM_HEADER:] = 1.0
        if betas is not None:
            m = PRM_HEADER
            for size, b in zip(sizes, betas):
                if b != 1.0:
                    prm[m:m + size] = b
                m += size
        prm[-1] = weight
        self.lvl = _layout(sizes, None if ref_ids is None else tuple(ref_ids))
        self.meta = np.array([meta_row(first_row=0, rows=M, first_level=0, levels=L, first_ref=0,
                                       refs=n_refs, first_rmap=0, hard_rows=mh, hard_start=M,
                                       slot=k, start_slot=-1,
                                       weight_slot=PRM_HEADER + M if weight < 1.0 else -1)],
                             dtype=np.int64)
        self.rows, self.fb, self.prm, self.k, self.L, self.M = rows, fb, prm, k, L, M
        self.refs_x = np.zeros((n_refs, n + 1))
        self.xs = np.empty((1, n))
        self.x = self.xs[0]
        self.out = np.zeros(7, dtype=np.int64)
        self.tq = np.zeros((3, 2))  # [2, 1]: the share of a step its damping withheld (last call)

    # views, for reading results (not on the per-tick path)
    @property
    def starts(self) -> np.ndarray:
        return self.lvl[0]

    @property
    def freedom(self) -> np.ndarray:
        return self.lvl[2, :self.L]

    @property
    def nqp(self) -> np.ndarray:
        return self.lvl[3, :self.L]

    @property
    def lo_b(self) -> np.ndarray:
        return self.fb[3, :self.M]

    @property
    def hi_b(self) -> np.ndarray:
        return self.fb[4, :self.M]

    def set_ref(self, r: int, x: np.ndarray) -> None:
        """The solution of offset cascade ``r`` is known: ``x``."""
        row = self.refs_x[r]
        row[:-1] = x
        row[-1] = 1.0


def stack(levels, hard: tuple[np.ndarray, np.ndarray], n: int, k: int, entries=None, ref_ids=None,
          n_refs: int = 0, weight: float = 1.0) -> Cascade:
    """The kernel's view of ``levels`` (and the ``hard`` block of :func:`hard_rows`) in
    snapshot slot ``k``: rows stacked, per-row β from ``entries`` (their ``beta``; None: all
    1), ``ref_ids[i]`` the offset solution level i is blended towards (−1: none); ``weight``
    < 1: a reference cascade of that weight (its hard rows widened and its levels damped by
    the kernel)."""
    betas = None if entries is None else [e.beta for e in entries]
    return Cascade(levels, hard, n, betas, ref_ids, n_refs, k, weight)


def no_hard_rows(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The empty hard rows for ``n`` variables (shared, never written)."""
    h = _EMPTY_HARD.get(n)
    if h is None:
        h = _EMPTY_HARD[n] = (np.zeros((0, n)), np.zeros((2, 0)))
    return h
