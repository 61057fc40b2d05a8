"""Cascade specs: a cascade is a tuple of :class:`Entry` (task, β, the cascade whose solution
the blended rows are offset by); the plain, blended (eqs. 11, 13-17), split (eqs. 20-22) and
grouped specs, and the blending of one level (eq. 11).

The builders name each β (:mod:`hqp_bench.transition.betas`) and take it from a source: the
tick's :class:`~hqp_bench.transition.betas.BetaValues` (the entries hold numbers: the spec
:class:`~hqp_bench.transition.solver.CascadeSolver` solves; a float ``s`` stands for
``BetaValues(s)``) or a tick program's :class:`~hqp_bench.transition.betas.BetaSlots` (the
entries hold the :class:`~hqp_bench.transition.betas.Beta` references that
:class:`~hqp_bench.transition.program.TickProgram` maps to its β slots).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Mapping, Sequence

import numpy as np

from hqp_bench.qp.problem import Level
from hqp_bench.transition.betas import (ONE, ONE_MINUS_S, S, Beta, BetaSource, BetaValues,
                                        avoidance_beta)
from hqp_bench.transition.plans import ARRIVE, KEEP, TransitionPlan

BetaOf = float | Beta  # what an entry holds for one β: its value, or the reference to it


class Entry:
    """One level of a cascade spec (an immutable value, hashable, compared by value).

    ``beta`` is one β (all rows) or a tuple (one per row), each a float or a
    :class:`~hqp_bench.transition.betas.Beta` reference (the module docstring); ``offset`` is
    the spec whose solution the blended rows are pulled towards (``None``: the task with its
    own bounds, ``beta`` 1.0 in either kind of spec).
    ``rows`` optionally selects a subset of the task's rows (e.g. a singular split).
    """

    __slots__ = ("task", "beta", "offset", "rows", "_hash")

    def __init__(self, task: str, beta: BetaOf | tuple[BetaOf, ...] = 1.0,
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


def beta_source(betas: BetaSource | float) -> BetaSource:
    """``betas`` itself, or ``BetaValues(s)`` for a profile value ``s``."""
    return BetaValues(betas) if isinstance(betas, (int, float)) else betas


def blended_spec(plan: TransitionPlan, betas: BetaSource | float, old: Spec | None = None,
                 new: Spec | None = None) -> Spec:
    """The blended cascade of a plan (eqs. 11, 13-17): an arriving task blended with β = s, a
    departing one with 1 - s, each plain where its β is full (``betas``: the module docstring).

    ``old``/``new`` are the cascades whose solutions the arriving/departing tasks are offset by
    (default: the plain old and new stacks).
    """
    betas = beta_source(betas)
    old = plain_spec(plan.old) if old is None else old
    new = plain_spec(plan.new) if new is None else new
    out = []
    for name in plan.order:
        k = plan.kind[name]
        ref = S if k == ARRIVE else ONE_MINUS_S
        if k == KEEP or betas.full(ref):
            out.append(_plain_entry(name))
        else:
            out.append(Entry(name, betas.beta(ref), old if k == ARRIVE else new))
    return tuple(out)


def split_spec(spec: Spec, split: Mapping[str, tuple[int, int, Beta]], betas: BetaSource) -> Spec:
    """Apply the singular split (eqs. 20-22) to the plain entries of ``spec`` (recursively).

    ``split[task] = (n_kept, n_singular, β_s)``: the task's level becomes its rotated rows
    ``Qᵀ J`` with the singular ones blended out towards the stack without them (eq. 11, β_s
    falling; ``β_s`` the split's :func:`~hqp_bench.transition.betas.split_beta`, taken from
    ``betas``); where β_s is off (0) only the kept rows remain.
    """
    if not split:
        return spec

    def visit(e: Entry) -> Entry:
        return e if e.offset is None else Entry(e.task, e.beta, split_spec(e.offset, split, betas),
                                                e.rows)

    ns = tuple(Entry(e.task, rows="ns") if (e.plain and e.rows == "" and e.task in split)
               else visit(e) for e in spec)
    out = []
    for e in spec:
        if e.plain and e.rows == "" and e.task in split:
            kept, sing, ref = split[e.task]
            if betas.off(ref):
                out.append(Entry(e.task, rows="ns"))
            else:
                out.append(Entry(e.task, (betas.beta(ONE),) * kept + (betas.beta(ref),) * sing,
                                 ns, "split"))
        else:
            out.append(visit(e))
    return tuple(out)


def with_group(group: str, rows: int, betas: BetaSource, reference: Spec, body: Spec) -> Spec:
    """Put the avoidance level ``group`` of ``rows`` rows on top of ``body`` (eq. 11, per-row
    β: :func:`~hqp_bench.transition.betas.avoidance_beta`, taken from ``betas``).

    Rows with β < 1 are offset by the solution of ``reference`` (the same stack without the
    group level); a fully active group needs no offset.
    """
    if not rows:
        return body
    refs = [avoidance_beta(i) for i in range(rows)]
    if all(betas.full(r) for r in refs):
        return (Entry(group),) + body
    return (Entry(group, tuple(betas.beta(r) for r in refs), reference),) + body


def reference_weight(entry: Entry, parent: float) -> float:
    """The weight ``w = 1 - β`` with which the offset cascade of ``entry`` enters its blended
    rows (eq. 11: ``(1 - β) J q̈_ref``): a transition entry's own; an avoidance or singular-split
    entry (per-row β) passes on the weight of the cascade it belongs to (``parent``; 1 for the
    applied cascade). The reference cascade is solved with its torque limits widened by
    ``1 / w`` (:func:`widened_hard`; docs/transitions.md, "Torque limits in the reference
    cascades"). The entry holds numbers (a spec built from
    :class:`~hqp_bench.transition.betas.BetaValues`)."""
    beta = entry.beta
    if type(beta) is float:
        return 1.0 - beta
    if isinstance(beta, Beta) or (type(beta) is tuple and any(isinstance(b, Beta) for b in beta)):
        raise TypeError(f"{entry.task}: β {beta!r} holds references, not values (a tick "
                        "program's spec; CascadeSolver solves a spec built from BetaValues)")
    return parent


def two_sided_rows(hard: Level) -> np.ndarray:
    """The rows of ``hard`` a reference widens: inequality rows with both bounds finite."""
    lo, hi = hard.lower, hard.upper
    return np.isfinite(lo) & np.isfinite(hi) & (lo != hi)


def widened_hard(hard: Level | None, weight: float) -> Level | None:
    """``hard`` for a reference cascade of weight ``w``: every two-sided inequality row widened
    about its middle by ``1 / w`` (``w = 0``: the row left free); equality and one-sided rows
    as they are. ``w >= 1`` (the applied cascade) returns ``hard`` itself."""
    if hard is None or weight >= 1.0:
        return hard
    lo, hi = hard.lower, hard.upper
    two_sided = two_sided_rows(hard)
    if weight <= 0.0:
        new_lo = np.where(two_sided, -np.inf, lo)
        new_hi = np.where(two_sided, np.inf, hi)
    else:
        lo_f, hi_f = np.where(two_sided, lo, 0.0), np.where(two_sided, hi, 0.0)  # finite
        mid, half = 0.5 * (lo_f + hi_f), 0.5 * (hi_f - lo_f) / weight
        new_lo = np.where(two_sided, mid - half, lo)
        new_hi = np.where(two_sided, mid + half, hi)
    return Level.trusted(hard.A, new_lo, new_hi, hard.name)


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


__all__ = ["BetaOf", "Entry", "Spec", "beta_source", "plain_spec", "blended_spec", "split_spec",
           "with_group", "blend_level", "reference_weight", "two_sided_rows", "widened_hard"]
