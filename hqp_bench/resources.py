"""Where the shipped data lives: the MJCF models and the scenarios, found through
:mod:`importlib.resources` so that an installed copy (``pip install .``) and a source checkout
(``pip install -e .``) find the same files from any working directory.

The data trees stay at the top of the repository (``models/``, ``scenarios/``, with any
subfolders); ``hqp_bench/data/models`` and ``hqp_bench/data/scenarios`` are symlinks to them, and
``pyproject.toml`` ships ``hqp_bench/data/**`` as package data, so a wheel (built directly or from
the sdist) holds real copies of the whole trees. This is the one module that knows that layout.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["data_dir", "models_dir", "scenarios_dir", "checkout_root"]


def data_dir(name: str) -> Path:
    """The shipped data folder ``name`` (``"models"`` or ``"scenarios"``) as a real path.

    In a source checkout the symlink is resolved, so messages name ``<repo>/scenarios/x.yaml``.
    """
    res = files("hqp_bench") / "data" / name
    path = Path(str(res))  # a regular (not zipped) install: the resource is a file-system path
    return path.resolve() if path.exists() else path


def models_dir() -> Path:
    """The shipped MJCF models (``panda.xml``, ...)."""
    return data_dir("models")


def scenarios_dir() -> Path:
    """The shipped scenarios (``swap3.yaml``, ...)."""
    return data_dir("scenarios")


def checkout_root() -> Path | None:
    """The source checkout this package runs from (the folder with ``pyproject.toml`` above
    ``hqp_bench/``), or ``None`` for an installed copy. Only developer tooling needs it: the
    goldens in ``tests/golden/`` and the git commit written into recordings."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").is_file() and (root / "hqp_bench").is_dir() else None
