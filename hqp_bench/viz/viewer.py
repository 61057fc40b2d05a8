"""Where the Rerun viewer is, whether it can open a window here, and how to start it.

One home for ``hqp-bench view`` and ``run --view`` (:mod:`hqp_bench.viz.view`,
:mod:`hqp_bench.viz.live`): the viewer is the ``rerun`` next to this Python (the venv's,
also when the venv is not activated and its ``bin/`` is not on ``PATH``), else the one on
``PATH``. Before a viewer is spawned, :func:`cannot_spawn` says in one line why it could not
open (no executable, no display), so that a headless machine gets that line at once rather
than a wait and the viewer's own log.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import Mapping

__all__ = ["viewer_executable", "display_problem", "cannot_spawn", "open_command"]


def viewer_executable(python: str | None = None, path: str | None = None) -> str | None:
    """The Rerun viewer executable: ``rerun`` beside ``python`` (default ``sys.executable``:
    the venv's ``bin/``), else ``rerun`` on ``path`` (default ``$PATH``); None without either."""
    name = "rerun.exe" if os.name == "nt" else "rerun"
    beside = Path(python or sys.executable).with_name(name)
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("rerun", path=path)


def display_problem(env: Mapping[str, str] | None = None, platform: str | None = None) -> str:
    """Why a viewer window cannot open here, or "": on Linux and the other X11 / Wayland
    systems a window needs ``DISPLAY`` or ``WAYLAND_DISPLAY`` (macOS and Windows always have a
    display for a desktop session)."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform in ("darwin", "win32", "cygwin"):
        return ""
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return ""
    return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def cannot_spawn(env: Mapping[str, str] | None = None) -> str:
    """"" when a viewer can be spawned, else the one-line reason (no executable, no display)."""
    if viewer_executable() is None:
        return (f"no Rerun viewer executable (no `rerun` beside {sys.executable} nor on PATH; "
                f"pip install rerun-sdk)")
    return display_problem(env)


def open_command(path: str | Path) -> str:
    """The command that opens ``path`` in the viewer: ``rerun PATH`` when that ``rerun`` (the
    one on ``PATH``) is this Python's, else the full path of this Python's viewer."""
    exe = viewer_executable()
    on_path = shutil.which("rerun")
    if exe is None or (on_path is not None and Path(on_path).resolve() == Path(exe).resolve()):
        return f"rerun {path}"
    return f"{exe} {path}"
