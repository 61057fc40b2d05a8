"""Continuous task transitions (Kim et al., Section III, eqs. 11-18). Pure numpy + the HQP.

Three pieces:

* **Activation profiles** β(t): cubic smoothstep (the authors' choice) and a tanh sigmoid
  (the paper names both), monotone, C¹, exactly 0 before and 1 after the transition.
* **Transition plans**: for any change of stack (insert, remove, replace, swap, any reordering,
  or several at once), which task keeps its full bounds (``keep``), which blends in from the
  old stack's solution (``arrive``, β: 0 → 1, eq. 11 insertion / the task moving up in eq. 17)
  and which blends out towards the new stack's solution (``depart``, β: 1 → 0, eq. 11 removal /
  the task moving down in eq. 17), and in which order the blended cascade holds them.
* **Cascade specs and their solver**: a cascade is a tuple of :class:`Entry` (task, β, the cascade
  whose solution the blended rows are offset by). :class:`CascadeSolver` solves a spec, solving
  the offset cascades first, every cascade at most once per tick, and every prefix shared by
  several cascades once.

The blended rows of a task with bounds ``[l, u]`` on ``J q̈`` (after ``J̇q̇``) are (eq. 11/17)::

    β l + (1-β) J q̈_ref  <=  J q̈  <=  β u + (1-β) J q̈_ref

with ``q̈_ref`` the solution of the offset cascade: at β = 1 the task is itself, at β = 0 it is
pinned to the value it has in ``q̈_ref`` (an infinite bound stays infinite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from hqp_bench.qp.core import stack
from hqp_bench.qp.hqp import CascadeState, HierarchicalQP, HQPStatus, Level

_NEED_REF = 10  # the kernel's "offset solution needed" status (see _cascade_kernel)

# ---------------------------------------------------------------------------- profiles


def smoothstep(s: float) -> float:
    """Cubic smoothstep 3s² - 2s³ on s clamped to [0, 1] (C¹, zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def tanh_sigmoid(s: float, steepness: float = 1.0) -> float:
    """A hyperbolic-tangent sigmoid that is exactly 0 at s <= 0 and 1 at s >= 1.

    ``½ (1 + tanh(k (s - ½) / (s (1 - s))))``: the argument runs from -∞ to +∞ over (0, 1)
    and its derivative ``((s - ½)² + ¼) / (s (1 - s))²`` is positive, so the profile is
    monotone, and every derivative vanishes at both ends (C^∞, flatter ends than smoothstep).
    """
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    arg = steepness * (s - 0.5) / (s * (1.0 - s))
    return 0.5 * (1.0 + math.tanh(arg))


PROFILES: dict[str, Callable[[float], float]] = {"smoothstep": smoothstep, "tanh": tanh_sigmoid}
STRATEGIES = ("continuous", "abrupt", "interpolate")


@dataclass(frozen=True)
class Activation:
    """β(t) rising from 0 at ``start`` to 1 at ``start + duration`` along a named profile."""

    start: float
    duration: float
    profile: str = "smoothstep"

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"unknown activation profile {self.profile!r}; "
                             f"choose one of {sorted(PROFILES)}")
        if not (math.isfinite(self.start) and math.isfinite(self.duration)) or self.duration < 0:
            raise ValueError(f"activation needs a finite start and a duration >= 0, "
                             f"got start={self.start}, duration={self.duration}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    def __call__(self, t: float) -> float:
        if self.duration == 0.0:
            return 1.0 if t >= self.start else 0.0
        return PROFILES[self.profile]((t - self.start) / self.duration)


# ---------------------------------------------------------------------------- plans

KEEP, ARRIVE, DEPART = "keep", "arrive", "depart"


@dataclass(frozen=True)
class TransitionPlan:
    """How the blended cascade is built for a change from ``old`` to ``new`` (names, top first).

    ``order`` lists every task of old ∪ new in the blended cascade's priority order (the old
    stack's structure, with inserted tasks placed in it) and ``kind[name]`` says how each is
    blended:

    * ``depart`` (β: 1 → 0, offset by the new stack's solution): removed tasks, and every task
      that some task overtakes, i.e. a task above it in the new stack was not above it in the
      old one (the task moving down in eq. 17, T_k in eq. 13-16, the removal of eq. 11);
    * ``arrive`` (β: 0 → 1, offset by the old stack's solution): inserted tasks (eq. 11,
      T_k̂ in eq. 13-16) and tasks that overtake others without being overtaken (the task
      moving up in eq. 17);
    * ``keep``: tasks whose set of higher-priority tasks does not change.

    Why this reproduces both stacks exactly (docs/transitions.md): at β_start every task with
    full bounds (keep, depart) has above it in the blended cascade everything that was above
    it in the old stack, and arriving tasks are pinned to the old solution; at β_end the same
    holds for the new stack with departing tasks pinned to the new solution.
    """

    old: tuple[str, ...]
    new: tuple[str, ...]
    order: tuple[str, ...]
    kind: Mapping[str, str]

    @staticmethod
    def build(old: Sequence[str], new: Sequence[str]) -> "TransitionPlan":
        old, new = tuple(old), tuple(new)
        for label, seq in (("old", old), ("new", new)):
            if len(set(seq)) != len(seq):
                raise ValueError(f"{label} stack has a task twice: {list(seq)}")
        old_set, new_set = set(old), set(new)
        above_old = {t: set(old[:i]) & new_set for i, t in enumerate(old)}
        above_new = {t: set(new[:i]) & old_set for i, t in enumerate(new)}
        kind: dict[str, str] = {}
        for name in old:
            if name not in new_set or not above_new[name] <= above_old[name]:
                kind[name] = DEPART
            elif above_old[name] - above_new[name]:
                kind[name] = ARRIVE
            else:
                kind[name] = KEEP
        order = list(old)
        pos_new = {t: i for i, t in enumerate(new)}
        for name in new:
            if name in old_set:
                continue
            kind[name] = ARRIVE
            # As low as possible: just above the first full-at-end task that is below it in new.
            at = len(order)
            for i, other in enumerate(order):
                if kind[other] != DEPART and pos_new.get(other, -1) > pos_new[name]:
                    at = i
                    break
            order.insert(at, name)
        return TransitionPlan(old, new, tuple(order), kind)

    @property
    def moving(self) -> tuple[str, ...]:
        """The tasks that blend (arrive or depart)."""
        return tuple(t for t in self.order if self.kind[t] != KEEP)

    def betas(self, s: float) -> dict[str, float]:
        """β of every task in ``order`` at profile value s in [0, 1]."""
        out = {}
        for name in self.order:
            k = self.kind[name]
            out[name] = 1.0 if k == KEEP else (s if k == ARRIVE else 1.0 - s)
        return out


# ---------------------------------------------------------------------------- cascades


class Entry:
    """One level of a cascade spec (an immutable value, hashable, compared by value).

    ``beta`` is a float (all rows) or a tuple (one per row); ``offset`` is the spec whose
    solution the blended rows are pulled towards (``None``: the task with its own bounds).
    ``rows`` optionally selects a subset of the task's rows (e.g. a singular split).
    """

    __slots__ = ("task", "beta", "offset", "rows", "_hash")

    def __init__(self, task: str, beta: float | tuple[float, ...] = 1.0,
                 offset: "tuple[Entry, ...] | None" = None, rows: str = "") -> None:
        # A few specs are built and looked up many times per tick: the hash is computed once
        # (nested tuples would otherwise rehash their whole tree on every lookup).
        s = object.__setattr__
        s(self, "task", task)
        s(self, "beta", beta)
        s(self, "offset", offset)
        s(self, "rows", rows)
        s(self, "_hash", hash((task, beta, offset, rows)))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Entry is immutable (tried to set {name!r})")

    def __reduce__(self):  # copy, deepcopy and pickle rebuild it through __init__
        return Entry, (self.task, self.beta, self.offset, self.rows)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Entry):
            return NotImplemented
        return (self._hash == other._hash and self.task == other.task
                and self.rows == other.rows and self.beta == other.beta
                and self.offset == other.offset)

    def __repr__(self) -> str:
        return (f"Entry(task={self.task!r}, beta={self.beta!r}, offset={self.offset!r}, "
                f"rows={self.rows!r})")

    @property
    def plain(self) -> bool:
        return self.offset is None


Spec = tuple[Entry, ...]


def plain_spec(names: Sequence[str]) -> Spec:
    """The cascade of the tasks ``names`` with their own bounds (top first)."""
    return _plain_spec(tuple(names))


@lru_cache(maxsize=1024)
def _plain_spec(names: tuple[str, ...]) -> Spec:
    # The same names give the same tuple object every tick: memo lookups hit by identity.
    return tuple(Entry(n) for n in names)


@lru_cache(maxsize=1024)
def _plain_entry(name: str) -> Entry:
    return Entry(name)


def blended_spec(plan: TransitionPlan, s: float, old: Spec | None = None,
                 new: Spec | None = None) -> Spec:
    """The blended cascade of a plan at profile value s (eqs. 11, 13-17).

    ``old``/``new`` are the cascades whose solutions the arriving/departing tasks are offset by
    (default: the plain old and new stacks).
    """
    old = plain_spec(plan.old) if old is None else old
    new = plain_spec(plan.new) if new is None else new
    betas = plan.betas(s)
    out = []
    for name in plan.order:
        k = plan.kind[name]
        b = betas[name]
        if k == KEEP or b >= 1.0:
            out.append(_plain_entry(name))
        else:
            out.append(Entry(name, b, old if k == ARRIVE else new))
    return tuple(out)


def split_spec(spec: Spec, split: Mapping[str, tuple[int, int, float]]) -> Spec:
    """Apply the singular split (eqs. 20-22) to the plain entries of ``spec`` (recursively).

    ``split[task] = (n_kept, n_singular, β_s)``: the task's level becomes its rotated rows
    ``Qᵀ J`` with the singular ones blended out towards the stack without them (eq. 11, β_s
    falling); at β_s = 0 only the kept rows remain.
    """
    if not split:
        return spec

    def visit(e: Entry) -> Entry:
        return e if e.offset is None else Entry(e.task, e.beta, split_spec(e.offset, split), e.rows)

    ns = tuple(Entry(e.task, rows="ns") if (e.plain and e.rows == "" and e.task in split)
               else visit(e) for e in spec)
    out = []
    for e in spec:
        if e.plain and e.rows == "" and e.task in split:
            kept, sing, beta = split[e.task]
            if beta <= 0.0:
                out.append(Entry(e.task, rows="ns"))
            else:
                out.append(Entry(e.task, (1.0,) * kept + (beta,) * sing, ns, "split"))
        else:
            out.append(visit(e))
    return tuple(out)


def with_group(group: str, beta: tuple[float, ...], reference: Spec, body: Spec) -> Spec:
    """Put the avoidance level ``group`` on top of ``body`` (eq. 11, per-row β).

    Rows with β < 1 are offset by the solution of ``reference`` (the same stack without the
    group level); a fully active group needs no offset.
    """
    if not beta:
        return body
    if all(b >= 1.0 for b in beta):
        return (Entry(group),) + body
    return (Entry(group, beta, reference),) + body


def blend_level(level: Level, beta: float | np.ndarray, x_ref: np.ndarray) -> Level:
    """Eq. (11): ``β l + (1-β) J x_ref <= J x <= β u + (1-β) J x_ref`` (per-row β allowed).

    An infinite bound stays infinite for every β, also β = 0: a one-sided row blends only its
    finite side, so at β = 0 it reads ``J x >= J x_ref`` (satisfied by the reference solution)
    rather than an equality. Both endpoints stay exact (the reference solution is feasible and
    optimal either way), and a one-sided row that enters or leaves at β = 0 while other blended
    rows are active does not pin anything.
    """
    ref = level.A @ x_ref
    lower, upper = level.lower, level.upper
    if lower is upper:
        # An equality level stays one: a single blended target (β may be per row).
        if type(beta) is not float:
            beta = np.asarray(beta, dtype=float)
        return Level.trusted_equality(level.A, beta * lower + (1.0 - beta) * ref, level.name)
    beta = np.asarray(beta, dtype=float)
    fin_lo, fin_hi = np.isfinite(lower), np.isfinite(upper)
    if fin_lo.all() and fin_hi.all():
        lo = beta * lower + (1.0 - beta) * ref
        hi = beta * upper + (1.0 - beta) * ref
    else:
        lo = np.where(fin_lo, beta * np.where(fin_lo, lower, 0.0) + (1.0 - beta) * ref, lower)
        hi = np.where(fin_hi, beta * np.where(fin_hi, upper, 0.0) + (1.0 - beta) * ref, upper)
    return Level.trusted(level.A, lo, hi, level.name)


LevelSource = Callable[[Entry], Level]


@dataclass
class CascadeSolver:
    """Solves cascade specs for one tick; every spec and every shared prefix at most once.

    ``levels(entry)`` returns the *unblended* level of an entry's task (rows selected); the
    solver applies the blending. Cascades are warm-started per role (``slot``) across ticks.
    Solved prefixes are kept in a trie (one dictionary per depth, keyed by entry), so finding
    the longest solved prefix of a spec costs one lookup per level.

    A blended entry reached with no freedom left cannot move the solution, so its offset
    cascade is not solved for it (the three-task swap skips a whole cascade that way on most
    ticks) and the level is recorded with its own, unblended bounds: its slack in
    :attr:`CascadeState.slacks` is then measured against those bounds.
    """

    hqp: HierarchicalQP
    hard: Level | None
    levels: LevelSource
    _trie: dict = field(default_factory=dict)
    _root: CascadeState | None = None
    _solutions: dict = field(default_factory=dict)
    n_qp: int = 0
    n_backend_qp: int = 0
    # the compiled core's trie: entry -> ((slot, depth) of its snapshot, children)
    _ctrie: dict = field(default_factory=dict)
    _croot: tuple | None = None
    _k: int = 0  # kernel slots used this tick
    _hard_block: tuple | None = None

    def solve(self, spec: Spec, slot: str = "main") -> "CascadeState | CompiledState":
        done = self._solutions.get(spec)
        if done is not None:
            return done
        if self.hqp.core == "compiled":
            state = self._solve_compiled(spec, slot)
            if state is not None:
                self._solutions[spec] = state
                return state
        return self._solve_reference(spec, slot)

    def _solve_compiled(self, spec: Spec, slot: str) -> "CompiledState | None":
        """The cascade by the compiled kernel: one call from the longest prefix another cascade
        of this tick has solved (its snapshot), one more after each offset cascade the kernel
        turns out to need. None when the kernel cannot settle it (the reference core then
        solves it, with the QP backend)."""
        hqp = self.hqp
        levels = [self.levels(e) for e in spec]
        if self._k == 0:
            hqp.check_columns([], self.hard)
        hqp.check_columns(levels, None)
        # offsets: one solution row per distinct offset spec
        ref_specs: list[Spec] = []
        ref_ids = []
        known: dict[Spec, int] = {}
        for e in spec:
            off = e.offset
            if off is None:
                ref_ids.append(-1)
            else:
                r = known.get(off)
                if r is None:
                    r = known[off] = len(ref_specs)
                    ref_specs.append(off)
                ref_ids.append(r)
        k = self._k
        self._k += 1
        if self._hard_block is None:
            self._hard_block = hqp.hard_block(self.hard)
        c = stack(levels, self._hard_block, hqp.n, k, spec, ref_ids, len(ref_specs))
        # (slot, depth) of the longest solved prefix; None: start from the hard rows
        src, node, i = _longest_prefix(self._ctrie, spec, self._croot)
        n = len(spec)
        src_k, src_j = src if src is not None else (-1, 0)
        j0 = i
        while True:
            info = hqp.run_compiled(c, src_k, src_j, j0)
            status, at, need, nqp = info.tolist()  # one conversion to Python ints
            if src_k < 0:
                self._croot = (k, 0)
            reached = at if status == _NEED_REF else (n if status == 0 else -1)
            if reached < 0:
                hqp.n_reference += 1
                return None
            self.n_qp += nqp
            for d in range(j0, reached):  # the prefixes solved: snapshots d+1 of slot k
                child: dict = {}
                node[spec[d]] = ((k, d + 1), child)
                node = child
            if status == 0:
                return CompiledState(c, levels, spec)
            ref = self.solve(ref_specs[need], slot=_offset_slot(slot, spec[at]))
            if not ref.ok:
                st = CompiledState(c, levels, spec)
                st.status, st.failed_level = ref.status, at
                st.message = f"offset cascade failed: {ref.message}"
                return st
            c.set_ref(need, ref.x)
            src_k, src_j, j0 = k, at, at

    def _solve_reference(self, spec: Spec, slot: str) -> CascadeState:
        state = self._root
        if state is None:
            # one tick's levels are never modified while it is solved: share factorisations
            state = self._root = self.hqp.begin(self.hard, slot, share_factorisations=True)
            self._count(None, state)
        # Longest prefix already solved this tick.
        state, node, i = _longest_prefix(self._trie, spec, state)
        n = len(spec)
        for i in range(i, n):
            entry = spec[i]
            lvl = self.levels(entry)
            if entry.offset is not None and state.ok and state.Z.shape[1] > 0:
                ref = self.solve(entry.offset, slot=_offset_slot(slot, entry))
                if not ref.ok:
                    state = state.copy().failed(ref.status, i, f"offset cascade failed: {ref.message}")
                    break
                lvl = blend_level(lvl, entry.beta, ref.x)
            before = state
            state = self.hqp.push(state, lvl, slot)
            self._count(before, state)
            child: dict = {}
            node[entry] = (state, child)
            node = child
        before = state
        state = self.hqp.finish(state, slot)
        self._count(before, state)
        self._solutions[spec] = state
        return state

    def _count(self, before: CascadeState | None, after: CascadeState) -> None:
        self.n_qp += after.n_qp - (before.n_qp if before else 0)
        self.n_backend_qp += after.n_backend - (before.n_backend if before else 0)


class CompiledState:
    """The outcome of one cascade solved by the compiled core (what the controller and the
    tests read of a :class:`~hqp_bench.qp.hqp.CascadeState`): ``x``, status, level solves,
    the freedom entering each level and, on demand, each level's slack against the bounds
    it was solved with (blended, or its own where no freedom was left)."""

    __slots__ = ("x", "status", "failed_level", "message", "n_backend", "_c", "_levels", "_spec")

    def __init__(self, c, levels: list[Level], spec: Spec) -> None:
        self.x = c.x
        self.status = HQPStatus.SOLVED
        self.failed_level: int | None = None
        self.message = ""
        self.n_backend = 0
        self._c, self._levels, self._spec = c, levels, spec

    @property
    def ok(self) -> bool:
        return self.status == HQPStatus.SOLVED

    @property
    def n_qp(self) -> int:
        return int(self._c.nqp.sum())

    @property
    def freedom(self) -> list[int]:
        return self._c.freedom.tolist()

    @property
    def names(self) -> list[str]:
        return [lvl.name for lvl in self._levels]

    @property
    def levels(self) -> list[Level]:
        """The levels as solved (blended bounds where the kernel blended them)."""
        c = self._c
        out = []
        for i, lvl in enumerate(self._levels):
            a, b = c.starts[i], c.starts[i + 1]
            out.append(Level.trusted(lvl.A, c.lo_b[a:b], c.hi_b[a:b], lvl.name))
        return out

    @property
    def slacks(self) -> list[np.ndarray]:
        bad = len(self._levels) if self.failed_level is None else self.failed_level
        return [lvl.slack(self.x) if i < bad else np.full(lvl.m, np.nan)
                for i, lvl in enumerate(self.levels)]


def _offset_slot(slot: str, entry: Entry) -> str:
    return f"{slot}>{entry.task}"


__all__ = [
    "Activation", "smoothstep", "tanh_sigmoid", "PROFILES", "STRATEGIES", "TransitionPlan",
    "Entry", "Spec", "plain_spec", "blended_spec", "split_spec", "with_group", "blend_level",
    "CascadeSolver",
    "KEEP", "ARRIVE", "DEPART",
]


def _longest_prefix(trie: dict, spec: tuple, root: Any) -> tuple[Any, dict, int]:
    """Walk a trie of solved prefixes (entry -> (value, child trie)) along ``spec``: the value
    stored for the longest solved prefix (``root`` if none), its child trie and its length."""
    value, node, i = root, trie, 0
    while i < len(spec):
        hit = node.get(spec[i])
        if hit is None:
            break
        value, node = hit
        i += 1
    return value, node, i
