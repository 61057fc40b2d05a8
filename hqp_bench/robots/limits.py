"""A robot's drive limits: the per-joint values its drives saturate at and check, and the
reflexes that check them (the data of a robot description; :mod:`hqp_bench.model.drives`
applies them)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np

#: the reflexes a drive can check, with the unit of the quantity each compares with its limit
REFLEX_UNITS = {"torque_rate": "Nm/s", "velocity": "rad/s", "acceleration": "rad/s^2",
                "jerk": "rad/s^3"}
REFLEX_KINDS = tuple(REFLEX_UNITS)

Limits = tuple[float, ...]


@dataclass(frozen=True)
class DriveLimits:
    """Per-joint drive limits (one value per joint) and the reflexes that check them.

    ``torque`` (Nm) is the saturation; ``torque_rate`` (Nm/s), ``velocity`` (rad/s),
    ``acceleration`` (rad/s²) and ``jerk`` (rad/s³) are checked by the reflexes named in
    ``reflexes`` (None: not given, and then not checkable). ``brake_torque`` (Nm) is what the
    closed brakes hold. ``source``: where the numbers come from."""

    torque: Limits
    torque_rate: Limits | None = None
    velocity: Limits | None = None
    acceleration: Limits | None = None
    jerk: Limits | None = None
    brake_torque: Limits | None = None  # None: the torque limit
    reflexes: tuple[str, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        n = len(self.torque)
        for kind in ("torque",) + REFLEX_KINDS + ("brake_torque",):
            v = getattr(self, kind)
            if v is None:
                continue
            if len(v) != n or not all(math.isfinite(x) and x > 0 for x in v):
                raise ValueError(f"drive limits: {kind} needs {n} finite values > 0, got {v!r}")
        for kind in self.reflexes:
            if kind not in REFLEX_UNITS:
                raise ValueError(f"drive limits: unknown reflex {kind!r} (choose from "
                                 f"{', '.join(REFLEX_KINDS)})")
            if getattr(self, kind) is None:
                raise ValueError(f"drive limits: the {kind} reflex needs {kind} limits")

    @property
    def n(self) -> int:
        return len(self.torque)

    def with_changes(self, reflexes: Sequence[str] | None = None, **limits: Any) -> "DriveLimits":
        """A copy with some limits (one value: every joint) and/or the reflex list replaced."""
        kw: dict[str, Any] = {}
        for kind, v in limits.items():
            if v is None:
                continue
            vals = [float(v)] * self.n if np.ndim(v) == 0 else [float(x) for x in v]
            kw[kind] = tuple(vals)
        if reflexes is not None:
            kw["reflexes"] = tuple(reflexes)
        return replace(self, **kw)

    def as_meta(self) -> dict:
        """JSON-ready, for a recording's metadata (``meta["drives"]``)."""
        d = asdict(self)
        d["reflexes"] = list(self.reflexes)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
