"""Building, caching and loading the compiled core (the kernels of this folder).

:func:`load` imports the kernel modules (:mod:`.cascade`, :mod:`.rows`), has numba compile
them or load them from its cache, fills this process's address tables (MuJoCo's C functions,
:data:`mujoco_at`; the helpers ``run_program`` calls by address,
:data:`hqp_bench.kernels.workspace.helper_at`) and returns the cascade kernel;
:func:`rows_kernel` returns the row kernel. ``core="reference"`` (the numpy cascade of
:mod:`hqp_bench.qp.hqp`) needs none of it; :class:`CoreUnavailable` says in one line why the
compiled core cannot be used.

**One cache key.** numba keys the cache of a function on that function's own file: it would
serve machine code built from an older version of a kernel file the function uses (a shared
code, a helper, a time law) or built with other options. So the cache folder is named by
:func:`build_key`, a hash over the build options and every file of this folder: an edit of any
kernel file, or a change of the options, is a new folder and a new build, with nothing to keep
in step by hand. The folder is under the package's own ``kernels/__pycache__`` when that is
writable, else under ``$NUMBA_CACHE_DIR`` or, unset, ``~/.cache/hqp-bench/numba``
(:func:`cache_dir`). :func:`load` reports the seconds it took (``compile_s``): seconds on the
first run after install, ~0.1 s from the cache. On a first build, a child process builds part
of the kernel into the same cache on a second core meanwhile (:func:`_start_helper_build`).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hqp_bench.kernels.codes import REF_HOLD, meta_row
from hqp_bench.kernels.workspace import Workspace, helper_at
from hqp_bench.machine import usable_cpus

CORES = ("compiled", "reference")

_kernel = None  # the module hqp_bench.kernels.cascade once loaded
_rows = None  # the module hqp_bench.kernels.rows once loaded
_floor = None  # the module hqp_bench.kernels.floor once built (floor_kernel)
_plant = None  # the module hqp_bench.kernels.plant_tick once loaded (plant_kernel)
_load_error: str | None = None
compile_s: float | None = None  # wall seconds the first load (compile or cache load) took
compiled_now = False  # True when that load compiled (numba's cache missed)


class CoreUnavailable(RuntimeError):
    """The compiled core cannot be built or loaded (the message names the cause)."""


KERNELS_DIR = Path(__file__).resolve().parent  # the kernel files: every .py file here


def build_key(folder: Path = KERNELS_DIR) -> str:
    """The key of the kernels' build and cache: a hash over the build options
    (:data:`BUILD_ENV`, :data:`INTERNAL_OPT`) and every ``.py`` file of ``folder`` (names and
    bytes, in name order). Any edit of a kernel file, or a change of the options, changes it."""
    h = hashlib.sha256(repr((sorted(BUILD_ENV.items()), INTERNAL_OPT)).encode())
    for path in sorted(folder.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def cache_dir(package_dir: Path | None = None) -> Path:
    """The folder numba caches the kernels in: ``hqp-bench-<build_key()>`` in the package's
    ``kernels/__pycache__`` (``package_dir``: that of another folder) when it is writable, else
    in ``$NUMBA_CACHE_DIR`` or, unset, ``~/.cache/hqp-bench/numba``. A ``$NUMBA_CACHE_DIR``
    that is that folder already (the helper process of a build inherits it) is kept."""
    name = f"hqp-bench-{build_key()}"
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and Path(given).name == name:
        return Path(given)
    if not given:
        here = (package_dir or KERNELS_DIR) / "__pycache__"
        try:
            here.mkdir(exist_ok=True)
            probe = here / f".write-test-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            return here / name
        except OSError:
            pass
    base = Path(given) if given else (Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                                      / "hqp-bench" / "numba")
    return base / name


def require_keyed_cache(module: str) -> None:
    """Raise ``ImportError`` unless numba caches into :func:`cache_dir` right now: a kernel
    module imported any other way than through :func:`load` would cache its code under
    numba's own key (its file alone), which can serve code built from other sources."""
    from numba.core import config

    if not config.CACHE_DIR or Path(config.CACHE_DIR).name != f"hqp-bench-{build_key()}":
        raise ImportError(f"{module} is imported through hqp_bench.kernels.build.load() "
                          "(which sets the kernels' cache folder), not directly")


def load():
    """The compiled kernel module, compiled (or loaded from numba's cache) on first call.

    Raises :class:`CoreUnavailable` with a one-line cause when numba is missing or the
    kernel does not build; ``core="reference"`` does not need it.
    """
    global _kernel, _rows, _plant, _load_error, compile_s
    if _kernel is not None:
        return _kernel
    if _load_error is not None:
        raise CoreUnavailable(_load_error)
    t0 = time.perf_counter()
    try:
        with _build_options():
            from numba import typeof

            from hqp_bench.kernels import cascade as K
            from hqp_bench.kernels import plant_tick as PK
            from hqp_bench.kernels import rows as RK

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
                                                                 helper_at)))
                _warm_up_rows(RK, in_helper=False)
                _compile_plant(PK)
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
    _kernel, _rows, _plant = K, RK, PK
    global compiled_now
    # any function built rather than loaded (a cache left half-filled rebuilds only a part)
    compiled_now = any(sum(f.stats.cache_misses.values())
                       for f in _kernel_functions((K, *K.MODULES, *RK.MODULES, PK)))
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


# What the kernel is built with, besides INTERNAL_OPT (see _build_options): numba's
# environment during the build. Both are in the build key.
BUILD_ENV = {"NUMBA_LOOP_VECTORIZE": "0"}


@contextmanager
def _build_options():
    """The options the kernel is built with (:data:`BUILD_ENV`, :data:`INTERNAL_OPT`) and its
    cache folder (:func:`cache_dir`), for the build only.

    * **LLVM's loop vectorizer off** (numba leaves the SLP vectorizer off already). The
      kernel's loops run over rows of a few to a few dozen entries, where the vectorized code is
      slower: measured (one sitting, replayed kernel calls, kernels built into fresh caches) 6.3
      → 5.9 µs on a swap3 transition tick, 14.0 → 12.8 µs on an obstacle tick, 4.0 → 3.8 µs on
      a singularity tick, with the same results (LLVM does not reassociate floating-point sums
      without fast-math).
    * **The kernel's internal functions optimised once**, in the entry that links them
      (:func:`_optimise_in_entry`).

    The vectorizer and the cache folder are set through the environment
    (``NUMBA_LOOP_VECTORIZE=0``, ``NUMBA_CACHE_DIR``) and numba's ``reload_config``, because
    numba re-reads its whole configuration from the environment whenever a ``NUMBA_*`` variable
    changes; everything is restored after, also on failure. numba fixes a function's cache
    folder when the function is defined, so the kernel modules, imported inside, keep theirs;
    other numba code of the process is not affected, unless it compiles or is defined in those
    seconds (a load from the cache compiles nothing)."""
    from numba.core import config, event

    env = {**BUILD_ENV, "NUMBA_CACHE_DIR": str(cache_dir())}
    saved_env = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    config.reload_config()
    try:
        with event.install_listener("numba:compile", _optimise_in_entry(config)):
            yield
    finally:
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        config.reload_config()


#: the modules of kernels/ (a function named _... of one is kernel-internal; see below)
KERNEL_MODULES = tuple(f"hqp_bench.kernels.{p.stem}" for p in sorted(KERNELS_DIR.glob("*.py"))
                       if p.stem != "__init__")
INTERNAL_OPT = 1  # the LLVM level of a kernel function only the kernel calls


def _optimise_in_entry(config):
    """A numba compile-event listener: while a kernel function that only the kernel calls is
    compiled (its name starts with ``_``) and that is linked into its callers (not called by
    address, ``arena.CALLED_AT``), numba's optimisation level is
    :data:`INTERNAL_OPT`; while anything else is, the level numba started with.

    numba links such a function's code into the module of every entry that calls it and runs
    the full optimisation over that whole module, inlining included; the function's own
    machine code is never run (nothing calls it from Python). Its own full optimisation was
    therefore repeated work, done again at every layer. Level 1 rather than 0: numba will not
    cache level-0 code of these functions (a dynamic global that only optimisation removes),
    and they would be rebuilt at every import. numba reads the level each time it builds a
    library's pass managers; were that to change, the kernel would simply be built at the
    level numba started with, as before. The level is in the build key (:func:`build_key`)."""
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

# What the helper process of a first build builds (with the small helpers they call, which
# both processes build): the level QP, the minimum-norm factors and a cascade's level, which
# run_program and the null-space update call by address (arena.CALLED_AT), the functions only
# they call, and the row functions of ROWS_IN_HELPER; meanwhile this process builds
# run_program, the null-space update and the other row functions. The level must be the
# helper's: it calls the factors directly, so a build of it here would build them here too (a
# race with the helper that tests/kernels/test_core.py caught). Measured on a quiet 2-core
# host, empty caches, whole first build: 19.7 / 19.9 s, against 18.1 / 24.4 s for the kernel
# before it was split (with every row function in the helper: 23.7 / 26.5 s; its part ended
# 11 s after this one's).
HELPER_BUILDS = ("_jacobi", "_qr_factor", "_svd_factor", "_min_norm_factor", "_lstsq",
                 "_lu_solve", "_polish", "_dual_active_set", "_hinge_solve", "_level_qp_hinge",
                 "_level_qp", "_solve_level")

# this process's addresses of MuJoCo's C functions that the row kernel calls
# (mujoco_calls.MUJOCO_CALLS, in its order; room for 16), filled in place by load
# (hqp_bench.kernels.mujoco_c.addresses), so that every holder of the array sees them
mujoco_at = np.zeros(16, dtype=np.int64)


def _set_mujoco_addresses(RK) -> None:
    """Fill :data:`mujoco_at` with the addresses of ``RK.MUJOCO_CALLS`` in this process."""
    from hqp_bench.kernels import mujoco_c

    if len(RK.MUJOCO_CALLS) > mujoco_at.shape[0]:
        raise RuntimeError(f"the row kernel calls {len(RK.MUJOCO_CALLS)} MuJoCo functions, "
                           f"build.mujoco_at holds {mujoco_at.shape[0]}")
    if not mujoco_at[:len(RK.MUJOCO_CALLS)].all():
        mujoco_at[:len(RK.MUJOCO_CALLS)] = mujoco_c.addresses(RK.MUJOCO_CALLS)


def _set_helper_addresses(K) -> None:
    """Fill :data:`~hqp_bench.kernels.workspace.helper_at`, the table ``run_program`` calls
    the helpers of ``arena.CALLED_AT`` through, with the addresses of their code in this process
    (compiled or loaded from the cache)."""
    if len(K.CALLED_AT) != helper_at.shape[0]:
        raise RuntimeError(f"the kernel calls {len(K.CALLED_AT)} helpers by address, "
                           f"workspace.helper_at holds {helper_at.shape[0]}")
    for i, name in enumerate(K.CALLED_AT):
        cres = getattr(K, name).overloads[K.SIGNATURES[name]]
        if cres.signature.return_type != K.CALLED_AT[name]:  # what its callers were built for
            raise RuntimeError(f"{name} returns {cres.signature.return_type}, declared "
                               f"{K.CALLED_AT[name]}")
        helper_at[i] = cres.library.get_pointer_to_function(cres.fndesc.mangled_name)
        if not helper_at[i]:
            raise RuntimeError(f"{name}'s compiled code does not define its own symbol")


def _compile_declared(K, names) -> None:
    """Compile (or load from the cache) the kernel's declared helpers ``names``, each with its
    declared signature (``arena.SIGNATURES``), in the order given; then no call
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
                               "order of arena.SIGNATURES, build.HELPER_BUILDS)")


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
    up to the last of :data:`HELPER_BUILDS`, in the order declared, and the row functions
    of :data:`ROWS_IN_HELPER`."""
    with _build_options():
        from hqp_bench.kernels import cascade as K
        from hqp_bench.kernels import rows as RK

        _compile_declared(K, _helper_names(K))
        _set_mujoco_addresses(RK)
        _warm_up_rows(RK, in_helper=True)


def _helper_names(K) -> list[str]:
    """What the helper process compiles: the declared helpers up to the last of
    :data:`HELPER_BUILDS`, in the order declared."""
    order = list(K.SIGNATURES)
    return order[:max(order.index(f) for f in HELPER_BUILDS) + 1]


def floor_kernel():
    """The floor loop (:mod:`hqp_bench.kernels.floor`), built (or loaded from the cache) on first
    use with the kernels' build options; only ``bench`` uses it, so :func:`load` does not."""
    global _floor
    if _floor is None:
        load()  # (the address table of MuJoCo's functions)
        with _build_options():
            import mujoco

            from hqp_bench.kernels import floor as F
            from hqp_bench.kernels.mujoco_c import handles

            m = mujoco.MjModel.from_xml_string(_WARM_UP_MODEL)
            d = mujoco.MjData(m)
            hd = handles(m, d)
            n = m.nv
            # no tick: only the build, for the types of every call
            F.floor_ticks(mujoco_at, hd, hd, d.qpos, d.qvel, d.qpos, d.qvel, 0, 2, d.site_xpos[0],
                          np.eye(n), np.eye(n), np.zeros((6, n)), np.zeros((6, n)),
                          np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6), np.zeros(6),
                          np.zeros(n), 0)
        _floor = F
    return _floor


def plant_signatures() -> dict:
    """The plant kernel's entries (:mod:`hqp_bench.kernels.plant_tick`) and the one signature
    each is built for: the plant's own buffers, C-contiguous and writable (a call with any
    other types raises ``TypeError``: nothing compiles at a call)."""
    from numba import types

    f1, i1, b1 = types.float64[::1], types.int64[::1], types.boolean[::1]
    f2 = types.float64[:, ::1]
    return {"drive_checks": (f1, f1, f1, f2, i1),
            "drive_write": (f1, f1, f1, f2, i1, f1, b1, f1),
            "plant_step": (i1, i1)}


def _compile_plant(PK) -> None:
    """Compile (or load from the cache) the plant kernel's entries for their signatures."""
    for name, args in plant_signatures().items():
        dispatcher = getattr(PK, name)
        dispatcher.compile(args)
        dispatcher.disable_compile()


def plant_kernel():
    """The plant's compiled per-tick work (:mod:`hqp_bench.kernels.plant_tick`), loaded with
    the core (:class:`CoreUnavailable` when it cannot be)."""
    if _plant is None:
        load()
    return _plant


def rows_kernel():
    """The compiled row assembly (:mod:`hqp_bench.kernels.rows`), loaded with the core."""
    if _rows is None:
        load()
    return _rows


def compiled_overload(dispatcher, args: tuple):
    """The compiled overload of the numba ``dispatcher`` for the types of ``args`` (its
    ``entry_point``), or the dispatcher itself where it has none (it then compiles or refuses,
    as when called). The dispatcher works out every argument's type on every call (about 30
    ns an array: 0.8 µs of ``run_program``'s 24, measured); the entry point does not, nor does
    it check them: call it only with arguments of the types of ``args``, the same objects on
    every call or arrays checked to have their dtype, dimensions, layout and writability
    (each caller says which, where it keeps one)."""
    overloads = getattr(dispatcher, "overloads", None)
    if not overloads:
        return dispatcher
    from numba import typeof

    cres = overloads.get(tuple(typeof(a) for a in args))
    return dispatcher if cres is None else cres.entry_point


# the row kernel's entries the helper process builds: the pair rows only, the others here
# (measured, see HELPER_BUILDS: the helper's part then ends about 5 s after this one's, not 11)
ROWS_IN_HELPER = ("pair_row",)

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
