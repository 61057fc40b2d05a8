"""MuJoCo's C functions called by the compiled row assembly itself, at their addresses.

In the 2 kHz loop a call through MuJoCo's Python bindings costs 1-5 µs, most of it the
binding's conversion and checks of its arguments, for work of well under a microsecond
(``mj_jacSite`` on 7 joints). The compiled core therefore calls the few functions a tick needs
(``mujoco_calls.MUJOCO_CALLS``) directly, with the raw ``mjModel*`` and ``mjData*`` of the
controller's own robot model (:func:`handles`), from inside the kernel calls that use their
results: the model update, the frame task's Jacobians, the loop's end-effector diagnostics;
and ``mj_step`` with the plant's own (:mod:`.plant_tick`).

:func:`addresses` finds the functions in the C library that the bindings load (the same file,
so the same code), and checks that library's version against the bindings' and each declaration
of ``MUJOCO_CALLS`` against the ``mujoco.h`` installed with them: a MuJoCo whose signature
changed is refused at load, with the function named, rather than called wrongly. What the
bindings check per call (array shapes, ids in range) the Python layer guarantees once: the
buffers are its own, C-contiguous (the kernel refuses any other layout at compile time), and
the ids were looked up by name.
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import mujoco
import numpy as np


def library_path() -> Path:
    """The MuJoCo C library of the installed bindings (``libmujoco.so.X``, ``.dylib``,
    ``mujoco.dll``, next to the package's ``__init__.py``)."""
    here = Path(mujoco.__file__).resolve().parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(here.glob(pattern))
        if found:
            return found[0]
    raise FileNotFoundError(f"MuJoCo's C library is not in {here} (libmujoco.so*, "
                            "libmujoco*.dylib or mujoco.dll)")


def header_path() -> Path:
    """The ``mujoco.h`` installed with the bindings."""
    path = Path(mujoco.__file__).resolve().parent / "include" / "mujoco" / "mujoco.h"
    if not path.is_file():
        raise FileNotFoundError(f"MuJoCo's C header is not at {path}: the C functions the "
                                "compiled core calls cannot be checked")
    return path


def declarations(header: str, names) -> dict[str, tuple[str, tuple[str, ...]]]:
    """``name -> (return type, parameter types)`` of the functions ``names`` as the header text
    declares them (``MJAPI ret name(params);``), the parameter names dropped and the spacing
    made canonical: ``const mjtNum point[3]`` reads ``const mjtNum[3]``, ``mjData *d``
    ``mjData*``. A name the header does not declare is missing from the result."""
    text = re.sub(r"/\*.*?\*/|//[^\n]*", " ", header, flags=re.S)
    out = {}
    for name in names:
        m = re.search(r"MJAPI\s+([^;(){}]*?)\b" + re.escape(name) + r"\s*\(([^)]*)\)\s*;", text)
        if m is None:
            continue
        params = tuple(_param_type(p) for p in m.group(2).split(",") if p.strip())
        out[name] = (_canonical(m.group(1)), () if params == ("void",) else params)
    return out


def _param_type(param: str) -> str:
    """A parameter's type without its name: ``const mjtNum point[3]`` -> ``const mjtNum[3]``."""
    p = " ".join(param.split())
    m = re.fullmatch(r"(.*?)\s*\b([A-Za-z_]\w*)\s*(\[\s*\w*\s*\])?", p)
    if m is None or not m.group(1) or m.group(1).endswith(("const", "struct")):
        return _canonical(p)  # no name given (``int``, ``const mjModel*``)
    return _canonical(m.group(1) + (m.group(3) or "").replace(" ", ""))


def _canonical(c_type: str) -> str:
    return re.sub(r"\s*\*\s*", "*", " ".join(c_type.split())).strip()


def addresses(calls: dict[str, tuple[str, tuple[str, ...]]]) -> np.ndarray:
    """The addresses of the functions ``calls`` (name -> declaration, as the row kernel
    declares them), in its order, in the library the bindings load; raises with the cause
    (library or header not found, another version, a declaration that differs)."""
    lib = ctypes.CDLL(str(library_path()))
    version = lib.mj_versionString
    version.restype = ctypes.c_char_p
    theirs = version().decode()
    if theirs != mujoco.__version__:
        raise RuntimeError(f"{library_path().name} is MuJoCo {theirs}, the bindings are "
                           f"{mujoco.__version__}")
    declared = declarations(header_path().read_text(errors="replace"), calls)
    table = np.zeros(len(calls), dtype=np.int64)
    for i, (name, ours) in enumerate(calls.items()):
        if name not in declared:
            raise RuntimeError(f"MuJoCo {theirs} does not declare {name} in mujoco.h")
        if declared[name] != ours:
            raise RuntimeError(f"MuJoCo {theirs} declares {name} as {_show(name, declared[name])}"
                               f", the compiled core calls {_show(name, ours)}")
        table[i] = ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0
        if not table[i]:
            raise RuntimeError(f"{name} has no address in {library_path().name}")
    return table


def _show(name: str, decl: tuple[str, tuple[str, ...]]) -> str:
    return f"{decl[0]} {name}({', '.join(decl[1])})"


def handles(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """``[mjModel*, mjData*, nv]`` of a model and its data, for the kernel's MuJoCo calls:
    valid while both objects live (their owner keeps them)."""
    if data.model._address != model._address:
        raise ValueError("handles: the data was not made for this model")
    return np.array([model._address, data._address, model.nv], dtype=np.int64)
