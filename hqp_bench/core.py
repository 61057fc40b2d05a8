"""The compiled real-time core of the cascade: loading it, its workspace, and one cascade solve.

``HierarchicalQP(n, core="compiled")`` (the default) and :class:`~hqp_bench.transition.
CascadeSolver` call :func:`CompiledCore.run` once per cascade (and once more per offset
cascade it turns out to need); the kernel itself is in :mod:`hqp_bench._cascade_kernel`
(numba, ``@njit(cache=True)``). ``core="reference"`` is the numpy cascade of
:mod:`hqp_bench.hqp`, which is also what a cascade the kernel cannot settle falls back to.

Compilation: numba compiles the kernel on first use and caches the machine code next to the
module (``__pycache__``); when that directory is not writable (an installed package), the cache
goes to ``$NUMBA_CACHE_DIR`` or, unset, ``~/.cache/hqp-bench/numba``. :func:`load` reports the
seconds it took (``compile_s``): seconds on the first run after install, ~0.1 s from the cache.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

CORES = ("compiled", "reference")

_kernel = None  # the module hqp_bench._cascade_kernel once loaded
_load_error: str | None = None
compile_s: float | None = None  # wall seconds the first load (compile or cache load) took


class CoreUnavailable(RuntimeError):
    """The compiled core cannot be built or loaded (the message names the cause)."""


def _cache_dir_ok() -> None:
    """Point numba's cache at a writable directory when the package's own is not."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = Path(__file__).resolve().parent / "__pycache__"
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
    global _kernel, _load_error, compile_s
    if _kernel is not None:
        return _kernel
    if _load_error is not None:
        raise CoreUnavailable(_load_error)
    t0 = time.perf_counter()
    try:
        _cache_dir_ok()
        from hqp_bench import _cascade_kernel as K

        _warm_up(K)
    except Exception as exc:  # noqa: BLE001 - any build/load failure is reported, in one line
        cause = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        _load_error = (f"compiled HQP core unavailable ({type(exc).__name__}: {cause}); "
                       f"use core='reference' (controller.core: reference)")
        raise CoreUnavailable(_load_error) from exc
    compile_s = time.perf_counter() - t0
    _kernel = K
    return K


def _warm_up(K) -> None:
    """Run the kernel once on a tiny problem: compiles every specialisation the solver uses."""
    ws = Workspace(2)
    A = np.array([[1.0, 0.0], [1.0, 1.0]])
    lo = np.array([0.5, -np.inf])
    hi = np.array([0.5, 0.2])
    c = Cascade(A, lo, hi, np.ones(2), np.array([0, 1, 2], dtype=np.int64),
                np.full(2, -1, dtype=np.int64), 0, np.eye(2), np.full(2, -1.0),
                np.full(2, 1.0), 0)
    ws.run(K, c, -1, 0, 0, 1e-9, 1e-7, 1e-9)


class Workspace:
    """Preallocated snapshot buffers of the cascades of one tick (grown, keeping their
    contents, when a tick needs more cascades, levels or inherited rows than seen before)."""

    def __init__(self, n: int, cascades: int = 4, levels: int = 8, rows: int = 64) -> None:
        self.n = n
        self.K = self.L = self.R = 0
        self._alloc(cascades, levels, rows)

    def _alloc(self, K: int, L: int, R: int) -> None:
        n = self.n
        old = None if self.K == 0 else (self.sx, self.sxp, self.sZ, self.sp, self.sC,
                                        self.sclo, self.schi, self.smc)
        sx = np.zeros((K, L + 1, n))
        sxp = np.zeros((K, L + 1, n))
        sZ = np.zeros((K, L + 1, n, n))
        sp = np.zeros((K, L + 1), dtype=np.int64)
        sC = np.zeros((K, R, n))
        sclo = np.zeros((K, R))
        schi = np.zeros((K, R))
        smc = np.zeros((K, L + 1), dtype=np.int64)
        if old is not None:
            k, l, r = self.K, self.L, self.R
            sx[:k, :l + 1] = old[0]
            sxp[:k, :l + 1] = old[1]
            sZ[:k, :l + 1] = old[2]
            sp[:k, :l + 1] = old[3]
            sC[:k, :r] = old[4]
            sclo[:k, :r] = old[5]
            schi[:k, :r] = old[6]
            smc[:k, :l + 1] = old[7]
        self.sx, self.sxp, self.sZ, self.sp = sx, sxp, sZ, sp
        self.sC, self.sclo, self.schi, self.smc = sC, sclo, schi, smc
        self.K, self.L, self.R = K, L, R
        self.x_out = np.zeros(n)
        self.info = np.zeros(4, dtype=np.int64)

    def ensure(self, K: int, L: int, R: int) -> None:
        if K > self.K or L > self.L or R > self.R:
            self._alloc(max(K, self.K, 2 * self.K if K > self.K else 0),
                        max(L, self.L), max(R, self.R, 2 * self.R if R > self.R else 0))

    def run(self, K, c: "Cascade", src_k: int, src_j: int, j0: int,
            rank_tol: float, feas_tol: float, relax_tol: float) -> np.ndarray:
        """One kernel call for cascade ``c`` (its own buffers kept across resumes); returns info."""
        self.ensure(c.k + 1, c.L, c.HA.shape[0] + c.A.shape[0])
        K.run_cascade(c.A, c.lo, c.hi, c.beta, c.starts, c.ref_of, c.refs, c.ready,
                      c.HA, c.hlo, c.hhi, c.k, src_k, src_j, j0, self.sx, self.sxp, self.sZ,
                      self.sp, self.sC, self.sclo, self.schi, self.smc, c.lo_b, c.hi_b,
                      c.freedom, c.nqp, c.x, self.info, rank_tol, feas_tol, relax_tol)
        return self.info


class Cascade:
    """The stacked rows of one cascade as the kernel reads them (see ``run_cascade``)."""

    __slots__ = ("A", "lo", "hi", "beta", "starts", "ref_of", "refs", "ready", "HA", "hlo",
                 "hhi", "k", "L", "lo_b", "hi_b", "freedom", "nqp", "x")

    def __init__(self, A, lo, hi, beta, starts, ref_of, n_refs, HA, hlo, hhi, k) -> None:
        n = A.shape[1]
        self.A, self.lo, self.hi, self.beta = A, lo, hi, beta
        self.starts, self.ref_of = starts, ref_of
        self.refs = np.zeros((n_refs, n))
        self.ready = np.zeros(n_refs, dtype=np.bool_)
        self.HA, self.hlo, self.hhi = HA, hlo, hhi
        self.k = k
        self.L = L = starts.shape[0] - 1
        M = A.shape[0]
        self.lo_b = np.empty(M)
        self.hi_b = np.empty(M)
        self.freedom = np.zeros(L, dtype=np.int64)
        self.nqp = np.zeros(L, dtype=np.int64)
        self.x = np.zeros(n)


_NO_REFS = np.zeros(0, dtype=np.int64)


def stack(levels, hard, n: int, k: int, entries=None, ref_ids=None, n_refs: int = 0) -> Cascade:
    """The kernel's view of ``levels`` (and the ``hard`` rows): rows stacked, per-row β from
    ``entries`` (their ``beta``; None: all 1), ``ref_ids[i]`` the offset solution level i is
    blended towards (−1: none)."""
    L = len(levels)
    starts = np.zeros(L + 1, dtype=np.int64)
    m = 0
    for i, lvl in enumerate(levels):
        m += lvl.A.shape[0]
        starts[i + 1] = m
    if L:
        A = np.concatenate([lvl.A for lvl in levels])
        lo = np.concatenate([lvl.lower for lvl in levels])
        hi = np.concatenate([lvl.upper for lvl in levels])
    else:
        A, lo, hi = np.zeros((0, n)), np.zeros(0), np.zeros(0)
    beta = np.ones(m)
    if entries is not None:
        for i, e in enumerate(entries):
            b = e.beta
            if b != 1.0:
                beta[starts[i]:starts[i + 1]] = b
    ref_of = np.full(L, -1, dtype=np.int64) if ref_ids is None else np.asarray(ref_ids, dtype=np.int64)
    if hard is None:
        HA, hlo, hhi = np.zeros((0, n)), np.zeros(0), np.zeros(0)
    else:
        HA, hlo, hhi = hard.A, hard.lower, hard.upper
    return Cascade(A, lo, hi, beta, starts, ref_of, n_refs, HA, hlo, hhi, k)
