"""Types shared by the controller and everything that reads its output without running it
(the trace, the MCAP recorder and reader, the viewer): importing this module pulls in no
controller, QP or MuJoCo code."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Event"]


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t``: kind in {transition_start, transition_end,
    task_inserted, task_removed, fallback, recovered, saturation} (the controller's) or
    {reflex, powered_off} (the plant's drives, :mod:`hqp_bench.model.drives`)."""

    t: float
    kind: str
    detail: str
