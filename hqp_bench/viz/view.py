"""Viewing runs in Rerun: one recording with every run overlaid, made for judging torque
continuity, with a blueprint and a 3D arm.

:func:`build_recording` turns ``(label, Trace)`` pairs into a Rerun recording, one
:class:`~hqp_bench.viz.logger.RunLogger` per run under the layout of
:func:`~hqp_bench.viz.blueprint.blueprint` (the live stream, :mod:`hqp_bench.viz.live`, uses
both too); :func:`view_main` is the ``hqp-bench view`` command (MCAP files in, viewer or
``.rrd`` out). The parts: :mod:`.blueprint` (layout, colours, diagnostics), :mod:`.logger`
(entity paths and what is logged), :mod:`.arm` (model geometry), :mod:`.meta` (what a run's
meta says).
"""

from __future__ import annotations

import sys
import uuid
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hqp_bench.signals.trace import Trace
from hqp_bench.viz.blueprint import (COLOR_KEY_MAX, KEY_ENTITY, PANDA_TORQUE_RATE_LIMIT, blueprint,
                                     color_key, entity_label, run_info, scenes)
from hqp_bench.viz.logger import RunLogger

__all__ = ["build_recording", "view_main"]


def _marker_level(runs: Sequence[tuple[str, Trace]]) -> float:
    """Height of the transition markers in the |Δτ| plot: just above the largest |Δτ| of all
    runs shown, so they sit over the data, never on it."""
    peak = 0.0
    for _, tr in runs:
        N = tr.n_ticks
        if N > 1:
            d = np.abs(np.diff(tr.tau[:N], axis=0))
            if np.isfinite(d).any():
                peak = max(peak, float(np.nanmax(d)))
    return peak if peak > 0 else 0.5 * PANDA_TORQUE_RATE_LIMIT * 1e-3


def build_recording(runs: list[tuple[str, Trace]], save: str | Path | None,
                    model_path: str | Path | None = None, *, spawn: bool = True) -> dict[str, Any]:
    """Log ``runs`` (label, trace) into one Rerun recording with :func:`blueprint`.

    ``save``: write an ``.rrd`` there (headless); otherwise spawn a viewer (``spawn=True``) and
    stream to it. ``model_path`` overrides each run's ``meta["model_path"]`` (default
    ``models/panda.xml``) for the 3D view and the joint limits; a model that does not load
    only drops those (a warning in the result). Returns a dict with ``entities`` (paths
    logged), ``warnings``, ``path`` (the .rrd or None), ``recording`` (the stream) and
    ``infos`` (the :class:`RunInfo` of each run).
    """
    import rerun as rr

    if not runs:
        raise ValueError("build_recording: no runs given")
    labels = [entity_label(lbl) for lbl, _ in runs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"build_recording: run labels are not unique as entity paths: {labels}")
    rec = rr.RecordingStream("hqp-bench", recording_id=uuid.uuid4())
    infos = [run_info(lbl, k, tr) for k, (lbl, tr) in enumerate(runs)]
    for group in scenes(infos).values():  # the first run of each scene solid, the rest ghosts
        for k, info in enumerate(group):
            info.ghost = k > 0
    bp = blueprint(infos)
    if save is not None:
        save = Path(save)
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save), default_blueprint=bp)
    elif spawn:
        from hqp_bench.viz.viewer import cannot_spawn, viewer_executable

        why = cannot_spawn()
        if why:
            raise RuntimeError(f"cannot open the Rerun viewer: {why}")
        # the venv's viewer, also when the venv is not activated (rec.spawn looks on PATH only)
        rr.spawn(connect=True, default_blueprint=bp, recording=rec,
                 executable_path=viewer_executable())
    level = _marker_level(runs)
    entities: list[str] = []
    warnings: list[str] = []
    if len(infos) > COLOR_KEY_MAX:
        rr.log(KEY_ENTITY, rr.TextDocument(color_key(infos), media_type=rr.MediaType.MARKDOWN),
               static=True, recording=rec)
    for info, (label, tr) in zip(infos, runs):
        if tr.n_ticks == 0:
            warnings.append(f"run {label!r} has no ticks")
            continue
        lg = RunLogger(rec, info, model_path=model_path, marker_level=level)
        lg.start(tr)
        lg.rows(tr, 0, tr.n_ticks, events=tr.events, last=True)
        lg.events(tr.events)
        lg.finish(tr)
        entities += lg.entities
        warnings += lg.warnings
    rec.flush()
    if save is not None:
        rec.disconnect()  # closes the file sink: the .rrd footer is written now
    return {"entities": entities, "warnings": warnings, "path": save, "recording": rec,
            "infos": infos}


def _unique_labels(paths: Sequence[Path]) -> list[str]:
    out: list[str] = []
    seen: dict[str, int] = {}
    for p in paths:
        lbl = entity_label(p.stem)
        if lbl in seen:
            seen[lbl] += 1
            lbl = f"{lbl}-{seen[lbl]}"
        else:
            seen[lbl] = 1
        out.append(lbl)
    return out


def view_main(paths: list[str], save: str | None, model_path: str | None = None) -> int:
    """``hqp-bench view RUN.mcap [RUN.mcap ...] [--save out.rrd]``: runs labelled by file stem
    (a repeated stem gets ``-2``, ``-3``...). Returns 0 on success, 2 on bad input (a missing
    or unreadable file, no files, a --save path not ending in .rrd; one line on stderr), 1 if
    no viewer can open here (no ``rerun`` executable, no display: one line, checked before the
    files are read) or Rerun itself fails."""
    from hqp_bench.io.record import load

    if not paths:
        print("hqp-bench view: no MCAP files given", file=sys.stderr)
        return 2
    if save is not None and Path(save).suffix != ".rrd":
        print(f"hqp-bench view: --save {save}: the output must end in .rrd", file=sys.stderr)
        return 2
    if save is None:
        from hqp_bench.viz.viewer import cannot_spawn

        why = cannot_spawn()
        if why:  # said at once, before the files are read and a viewer is waited for
            print(f"hqp-bench view: cannot open the Rerun viewer: {why}; write a file instead "
                  f"with --save out.rrd", file=sys.stderr)
            return 1
    files = [Path(p) for p in paths]
    runs = []
    for label, p in zip(_unique_labels(files), files):
        try:
            runs.append((label, load(p)))
        except (FileNotFoundError, ValueError) as exc:
            print(f"hqp-bench view: {exc}", file=sys.stderr)
            return 2
    try:
        result = build_recording(runs, save, model_path=model_path)
    except (FileNotFoundError, ValueError) as exc:
        print(f"hqp-bench view: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - e.g. the viewer could not be spawned
        hint = "" if save is not None else " (use --save out.rrd to write a file instead)"
        print(f"hqp-bench view: {type(exc).__name__}: {exc}{hint}", file=sys.stderr)
        return 1
    for w in result["warnings"]:
        print(f"hqp-bench view: warning: {w}", file=sys.stderr)
    if save is not None:
        from hqp_bench.viz.viewer import open_command

        print(f"wrote {save} ({len(runs)} run{'s' if len(runs) != 1 else ''}); open with: "
              f"{open_command(save)}")
    return 0
