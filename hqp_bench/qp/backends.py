"""QP backends behind :class:`hqp_bench.qp.hqp.HierarchicalQP`.

Every backend solves ``min ½ vᵀ H v + gᵀ v  s.t.  lo <= G v <= hi`` (H positive definite,
bounds of magnitude >= 1e19 meaning "none") and keeps whatever per-problem state it needs
under the ``key`` it is given (one key per level slot and problem shape), so that it can be
warm-started from the previous tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hqp_bench.registry import Registry

#: bounds of magnitude >= INF_BOUND mean "no bound" to every backend; the HQP clips infinite
#: bounds to +-BIG_BOUND (> INF_BOUND) before handing them over. One coupled pair, kept here.
INF_BOUND = 1e19
BIG_BOUND = 1e20
_INF_BOUND = INF_BOUND


@dataclass
class QPResult:
    """What a backend returns: ``x`` (None when unusable), success, and a failure reason."""

    x: np.ndarray | None
    ok: bool
    reason: str = ""  # "", "max_iter", "infeasible", "numerical"
    pins: np.ndarray | None = None  # rows (in x) active on the whole optimal set, set by the HQP
    backend: bool = True  # False when the HQP's own active-set step answered without a backend
    withheld: float = 0.0  # the HQP's damping of the level (hqp_bench.qp.damping.withheld)


class QPBackend(Protocol):
    name: str

    def solve(self, key: tuple, H: np.ndarray, g: np.ndarray, G: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, warm: bool) -> QPResult: ...


#: The registered QP backends by name: the one list that the scenario schema
#: (``controller.backend``), the CLI's ``--backend`` choices and the docs read.
BACKENDS: Registry[type] = Registry("QP backend")
DEFAULT_BACKEND = "proxsuite"


def register_backend(cls: type) -> type:
    """Class decorator: make a backend class selectable by its ``name``."""
    return BACKENDS.register(cls.name, cls)


def backend_names() -> tuple[str, ...]:
    """The registered backend names, the default first."""
    return (DEFAULT_BACKEND,) + tuple(sorted(n for n in BACKENDS if n != DEFAULT_BACKEND))


@register_backend
class ProxsuiteBackend:
    """proxsuite's dense ProxQP, one persistent QP object per key (warm start)."""

    name = "proxsuite"

    def __init__(self, eps_abs: float = 1e-9, max_iter: int = 300) -> None:
        import proxsuite

        self._px = proxsuite.proxqp
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self._qps: dict[tuple, object] = {}

    def _new(self, nv: int, nc: int):
        qp = self._px.dense.QP(nv, 0, nc)
        st = qp.settings
        st.eps_abs = self.eps_abs
        st.eps_rel = 0.0
        st.eps_primal_inf = 1e-9
        st.max_iter = self.max_iter
        st.verbose = False
        return qp

    def solve(self, key: tuple, H: np.ndarray, g: np.ndarray, G: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, warm: bool) -> QPResult:
        nv, nc = H.shape[0], G.shape[0]
        Gm = G if nc else None
        lm = lo if nc else None
        hm = hi if nc else None
        qp = self._qps.get(key) if warm else None
        if qp is None:
            qp = self._new(nv, nc)
            qp.init(H, g, None, None, Gm, lm, hm)
            qp.solve()  # the first solve after init must be cold (a warm start of a fresh object crashes)
            if warm:
                qp.settings.initial_guess = self._px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                self._qps[key] = qp
            else:
                self._qps.pop(key, None)
        else:
            qp.update(H, g, None, None, Gm, lm, hm)
            qp.solve()
        status = qp.results.info.status
        S = self._px.QPSolverOutput
        x = np.array(qp.results.x, dtype=float)
        if status == S.PROXQP_SOLVED:
            return QPResult(x, True)
        self._qps.pop(key, None)  # never warm-start from a failed result
        if status == S.PROXQP_MAX_ITER_REACHED:
            return QPResult(x, False, "max_iter")
        if status in (S.PROXQP_PRIMAL_INFEASIBLE, S.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE):
            return QPResult(x, False, "infeasible")
        return QPResult(x, False, "numerical")


@register_backend
class QuadprogBackend:
    """quadprog's Goldfarb-Idnani dual active-set method: exact, always cold."""

    name = "quadprog"

    def __init__(self) -> None:
        import quadprog

        self._qp = quadprog

    def solve(self, key: tuple, H: np.ndarray, g: np.ndarray, G: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, warm: bool) -> QPResult:
        eq = np.abs(hi - lo) <= 1e-14 * (1.0 + np.abs(lo))
        has_lo = ~eq & (lo > -_INF_BOUND)
        has_hi = ~eq & (hi < _INF_BOUND)
        Cm = np.vstack([G[eq], G[has_lo], -G[has_hi]])
        b = np.concatenate([lo[eq], lo[has_lo], -hi[has_hi]])
        try:
            if Cm.shape[0]:
                x = self._qp.solve_qp(H, -g, Cm.T.copy(), b, int(np.count_nonzero(eq)))[0]
            else:
                x = self._qp.solve_qp(H, -g)[0]
        except ValueError as exc:
            reason = "infeasible" if "inconsistent" in str(exc) else "numerical"
            return QPResult(None, False, reason)
        return QPResult(np.asarray(x, dtype=float), True)


def make_backend(name: str) -> QPBackend:
    """A registered backend by name (:func:`backend_names`; ``proxsuite`` is the default)."""
    try:
        return BACKENDS[name]()
    except KeyError:
        raise ValueError(f"unknown QP backend {name!r}; choose one of "
                         f"{', '.join(backend_names())}") from None
