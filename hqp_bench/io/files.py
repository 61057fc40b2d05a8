"""Files given on the command line, checked before they are used (issue 33).

Inputs (a scenario, a sweep file, a model, a recording) must be regular files: a FIFO would
block the read forever, ``/dev/zero`` never ends, ``/dev/null`` and a directory are not what
they are named for. A text input is read up to a size limit, so an endless or huge file is a
one-line error, not a MemoryError. Outputs are checked before the work starts (the folder can
be made and written) and written through a temporary file in the same folder, renamed over
the target only when complete: two runs with the same ``--out`` never interleave, and a
reader never sees half a file under the final name.

Imports nothing heavy: reading a recording passes through here.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import Iterator

#: the largest text input read (a scenario, a sweep file); the shipped ones are < 10 kB
MAX_TEXT_BYTES = 4 << 20


class InputFileError(ValueError):
    """An input that is missing or not a regular file, or a text input too large to read;
    ``str()`` is one line naming the file."""


class OutputPlaceError(OSError):
    """An output place that cannot be written; ``str()`` is one line naming it."""

    def __str__(self) -> str:  # OSError's own str() adds "[Errno n]"
        return self.args[0] if self.args else super().__str__()


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_input_file(path: str | Path, what: str = "file") -> Path:
    """``path`` as a Path if it is an existing regular file (symlinks followed); otherwise an
    :class:`InputFileError` (FileNotFoundError for a missing one) naming it and what it is."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: {what} does not exist") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(f"{p}: the {what} is {_kind(st.st_mode)}, not a regular file")
    return p


def read_input_text(path: str | Path, what: str = "file", limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes (one-line errors)."""
    p = check_input_file(path, what)
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise InputFileError(f"{p}: the {what} is larger than {limit >> 20} MiB; not a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{p}: the {what} is not UTF-8 text (byte {exc.start})") from None


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: the file it names and the reason, no ``[Errno n]``."""
    if isinstance(exc, OutputPlaceError):
        return str(exc)
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    return reason


def _dir_problem(p: Path, what: str, make: bool = True) -> str:
    """Why files cannot be made in the folder ``p`` (made, with its parents, if missing and
    ``make``), or ''."""
    for parent in (p, *p.parents):
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                return f"{parent} is a file, not a folder"
            break
    if not make and not p.is_dir():
        return f"the {what} {p} does not exist"
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot make the {what} {p}: {exc.strerror or exc}"
    try:
        fd, probe = tempfile.mkstemp(prefix=".hqp-bench-probe-", dir=p)
    except OSError as exc:
        return f"cannot write into the {what} {p}: {exc.strerror or exc}"
    os.close(fd)
    os.unlink(probe)
    return ""


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Make the folder ``path`` (and its parents) and check a file can be created in it, before
    any work is done; an :class:`OutputPlaceError` naming it otherwise."""
    p = Path(path)
    why = _dir_problem(p, what)
    if why:
        raise OutputPlaceError(f"{p}: {why}")
    return p


def check_output_file(path: str | Path, what: str = "output file", make_folder: bool = True) -> Path:
    """Check that ``path`` can be written (its folder made, unless not ``make_folder``, and
    writable; the path itself not a folder) before the work that produces it starts."""
    p = Path(path)
    if p.is_dir():
        raise OutputPlaceError(f"{p}: the {what} is a folder")
    if p.exists() and not p.is_file():
        raise OutputPlaceError(f"{p}: the {what} exists and is not a regular file")
    why = _dir_problem(p.parent, "folder", make=make_folder)
    if why:
        raise OutputPlaceError(f"{p}: the {what} cannot be written: {why}")
    return p


def temp_path_for(path: str | Path) -> Path:
    """The temporary name a file is written under before :func:`os.replace` gives it its
    name: ``<name>.partial-<pid>`` in the same folder (so the rename is atomic), unique to
    this process, and visible: after a ``kill -9`` it is what is left of the file."""
    p = Path(path)
    return p.with_name(f"{p.name}.partial-{os.getpid()}")


@contextlib.contextmanager
def atomic_output(path: str | Path, mode: str = "w", **open_kw) -> Iterator:
    """``with atomic_output(p) as f: f.write(...)``: written to a temporary file, renamed to
    ``p`` when the block ends without an exception (else removed). Never a half-written ``p``."""
    p = Path(path)
    tmp = temp_path_for(p)
    f = open(tmp, mode, **open_kw)
    try:
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file (see :func:`atomic_output`)."""
    with atomic_output(path, "w", encoding="utf-8") as f:
        f.write(text)
    return Path(path)


__all__ = ["InputFileError", "OutputPlaceError", "check_input_file", "read_input_text",
           "check_output_dir", "check_output_file", "atomic_output", "write_text_atomic",
           "temp_path_for", "describe_os_error", "MAX_TEXT_BYTES"]
