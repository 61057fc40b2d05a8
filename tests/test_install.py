"""A plain (non-editable) install works from any folder: the models and scenarios ship as package
data and are found through importlib.resources, not through the source checkout.

The route is the one a user's ``pip install .`` takes from a release: sdist -> wheel -> install.
It needs no downloads: the wheel is built with this environment's setuptools
(``--no-build-isolation``) and installed with ``--no-deps`` into a fresh venv whose dependencies
come from this environment's site-packages (its path in a ``.pth`` file, plus the dependencies'
own ``.pth`` hooks, but not the hook of this environment's editable install of hqp_bench).
"""

import subprocess
import sys
import sysconfig
import tarfile
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, timeout=300):
    res = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True,
                         timeout=timeout)
    assert res.returncode == 0, f"{cmd} exited {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res


def _shipped(folder: str) -> set[str]:
    """Every file of a top-level data tree, relative to the repository (subfolders included)."""
    return {p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's bin folder, the wheel) after sdist -> wheel -> install --no-deps."""
    tmp = tmp_path_factory.mktemp("install")
    dist = tmp / "dist"
    code = f"from setuptools import build_meta as b; print(b.build_sdist({str(dist)!r}))"
    sdist = dist / _run([sys.executable, "-c", code], cwd=ROOT).stdout.strip().splitlines()[-1]
    with tarfile.open(sdist) as tf:
        if hasattr(tarfile, "data_filter"):  # Python >= 3.11.4
            tf.extractall(tmp / "src", filter="data")
        else:
            tf.extractall(tmp / "src")
    src = next((tmp / "src").iterdir())
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
          "--wheel-dir", dist, src], cwd=tmp)
    wheel = next(dist.glob("*.whl"))
    env = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env)
    py = env / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp).stdout.strip())
    here = sorted({sysconfig.get_path("purelib"), sysconfig.get_path("platlib")})
    (site / "00_hqp_bench_test_deps.pth").write_text("\n".join(here) + "\n")
    for d in here:  # the dependencies' own .pth hooks (proxsuite's cmeel prefix), but not ours
        for pth in Path(d).glob("*.pth"):
            if not pth.name.startswith("__editable__"):
                (site / pth.name).write_text(pth.read_text())
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--quiet", "--no-deps", wheel],
         cwd=tmp)
    return env / "bin", wheel


def test_the_wheel_ships_the_whole_models_and_scenarios_trees(installed):
    _, wheel = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in _shipped("models") | _shipped("scenarios"):
        assert f"hqp_bench/data/{rel}" in names, rel


def test_installed_copy_runs_from_another_folder(installed, tmp_path):
    bindir, _ = installed
    where = _run([bindir / "python", "-c", "import hqp_bench, hqp_bench.resources as r; "
                  "print(hqp_bench.__file__); print(r.scenarios_dir()); print(r.checkout_root())"],
                 cwd=tmp_path).stdout.split("\n")
    assert str(ROOT) not in where[0] and str(ROOT) not in where[1], where  # not the checkout
    assert where[2] == "None"
    out = _run([bindir / "hqp-bench", "list"], cwd=tmp_path).stdout
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert sorted(names) == sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))
    _run([bindir / "hqp-bench", "run", "swap3", "--set", "duration=0.2", "--quiet",
          "--out", tmp_path / "runs"], cwd=tmp_path)
    assert (tmp_path / "runs" / "swap3.mcap").is_file()
    assert "solver failures       0" in _run([bindir / "hqp-bench", "demo"], cwd=tmp_path).stdout
