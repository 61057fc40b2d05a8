"""The layer contract of the package (``pyproject.toml``'s ``[tool.importlinter]``, checked
by import-linter's ``lint-imports``): every subpackage and top-level module is in one layer,
each layer imports only the layers below it (imports inside functions included), so there is
no import cycle between subpackages."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import hqp_bench

ROOT = Path(__file__).resolve().parents[1]


def _contract() -> dict:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in cfg["contracts"] if c["id"] == "layers"]
    return contract


def _lint(config: Path) -> subprocess.CompletedProcess:
    code = ("import sys\nfrom importlinter.cli import lint_imports\n"
            f"sys.exit(lint_imports(config_filename={str(config)!r}, no_cache=True, "
            "no_logo=True))\n")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_every_subpackage_and_module_is_in_one_layer():
    named = [m.strip() for layer in _contract()["layers"] for m in layer.split("|")]
    assert len(named) == len(set(named)), named
    present = {f"hqp_bench.{m.name}" for m in pkgutil.iter_modules(hqp_bench.__path__)}
    assert present == set(named), (present - set(named), set(named) - present)


def test_the_layer_contract_holds():
    res = _lint(ROOT / "pyproject.toml")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Contracts: 1 kept, 0 broken." in res.stdout, res.stdout


def test_the_check_sees_an_import_against_the_layers(tmp_path):
    """The check above can fail: with the compiled kernels put above the HQP package that
    calls them, lint-imports reports the contract broken and names the import."""
    config = tmp_path / "upside_down.toml"
    config.write_text('[tool.importlinter]\nroot_package = "hqp_bench"\n\n'
                      '[[tool.importlinter.contracts]]\nid = "x"\nname = "upside down"\n'
                      'type = "layers"\nlayers = ["hqp_bench.kernels", "hqp_bench.qp"]\n')
    res = _lint(config)
    assert res.returncode != 0
    assert "Contracts: 0 kept, 1 broken." in res.stdout, res.stdout
    assert "hqp_bench.qp.hqp -> hqp_bench.kernels" in res.stdout, res.stdout
