"""The one registry class: named entries in registration order, each name taken once.

The task types (:data:`hqp_bench.tasks.registry.TASK_TYPES`), the trajectory kinds
(:data:`hqp_bench.trajectory.TRAJECTORY_KINDS`), the avoidance kinds
(:data:`hqp_bench.limits.avoidance.AVOIDANCE_KINDS`), the recorded signals
(:data:`hqp_bench.signals.registry.SIGNALS`), the QP backends
(:data:`hqp_bench.qp.backends.BACKENDS`), the HQP cores (:data:`hqp_bench.qp.cores.HQP_CORES`),
the transition strategies
(:data:`hqp_bench.transition.strategies.STRATEGY_REGISTRY`) and the robots
(:data:`hqp_bench.robots.ROBOTS`) are each a :class:`Registry`. It reads like the
dict it replaces (``name in reg``, ``reg[name]``, ``list(reg)`` in registration order); only
:meth:`Registry.register` adds. A registry whose entries were read whole into something that
cannot grow (the scenario schema's tagged union) is :meth:`Registry.seal`-ed: an entry added
later could not be used, so adding one raises and says why.

A leaf module: it imports nothing of the package.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Generic, TypeVar

__all__ = ["Registry"]

T = TypeVar("T")


def _label(entry: object) -> str:
    return getattr(entry, "__name__", None) or repr(entry)


class Registry(Mapping[str, T], Generic[T]):
    """Entries by name, in registration order. ``what`` names an entry in messages
    (``"task type"``: ``task type 'frame' is registered twice (A and B)``)."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._entries: dict[str, T] = {}
        self._sealed: str | None = None  # why nothing can join any more (None: open)

    def register(self, name: str, entry: T) -> T:
        """Enter ``entry`` under ``name`` and return it. Entering the very same entry again is a
        no-op (a module imported twice); another entry under a taken name is a ``ValueError``;
        any entry after :meth:`seal` a ``RuntimeError``."""
        if self._sealed is not None:
            raise RuntimeError(f"{self.what} {name!r} registered after {self._sealed}")
        old = self._entries.get(name)
        if old is not None and old is not entry:
            raise ValueError(f"{self.what} {name!r} is registered twice "
                             f"({_label(old)} and {_label(entry)})")
        self._entries[name] = entry
        return entry

    def unregister(self, name: str) -> None:
        """Remove ``name`` (a test's throwaway entry); a ``KeyError`` if it is not there."""
        del self._entries[name]

    def seal(self, why: str) -> None:
        """From now on :meth:`register` raises ``RuntimeError("<what> '<name>' registered after
        <why>")``. Sealing again keeps the first reason."""
        if self._sealed is None:
            self._sealed = why

    @property
    def sealed(self) -> bool:
        return self._sealed is not None

    def names(self) -> tuple[str, ...]:
        """Every name, in registration order."""
        return tuple(self._entries)

    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._entries) or 'empty'})"
