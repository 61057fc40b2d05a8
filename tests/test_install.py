"""A plain (non-editable) install works from any folder: the models and scenarios ship as package
data and are found through importlib.resources, not through the source checkout.

The route is the one a user's ``pip install .`` takes from a release: sdist -> wheel -> install.
It needs no downloads: the wheel is built with this environment's setuptools
(``--no-build-isolation``) and installed with ``--no-deps`` into a fresh venv whose dependencies
come from this environment's site-packages (its path in a ``.pth`` file, plus the dependencies'
own ``.pth`` hooks, but not the hook of this environment's editable install of hqp_bench).
"""

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
import threading
import time
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


_cancel = threading.Event()  # set when the session ends without having waited for the install
_running: set = set()  # its subprocess of the moment (terminated on cancel)


def _run(cmd, cwd, env=None, timeout=300):
    if _cancel.is_set():
        raise RuntimeError("the install job was cancelled")
    proc = subprocess.Popen([str(c) for c in cmd], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    _running.add(proc)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"{cmd} took more than {timeout} s\n{out}\n{err}") from None
    finally:
        _running.discard(proc)
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}\n{out}\n{err}"
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _shipped(folder: str) -> set[str]:
    """Every file of a top-level data tree, relative to the repository (subfolders included)."""
    return {p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def _install(tmp: Path, env: dict) -> tuple[Path, Path]:
    """(the venv's bin folder, the wheel) after sdist -> wheel -> install --no-deps."""
    dist = tmp / "dist"
    code = f"from setuptools import build_meta as b; print(b.build_sdist({str(dist)!r}))"
    sdist = dist / _run([sys.executable, "-c", code], ROOT, env).stdout.strip().splitlines()[-1]
    with tarfile.open(sdist) as tf:
        if hasattr(tarfile, "data_filter"):  # Python >= 3.11.4
            tf.extractall(tmp / "src", filter="data")
        else:
            tf.extractall(tmp / "src")
    src = next((tmp / "src").iterdir())
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
          "--wheel-dir", dist, src], tmp, env)
    wheel = next(dist.glob("*.whl"))
    venv_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(venv_dir)
    py = venv_dir / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     tmp, env).stdout.strip())
    here = sorted({sysconfig.get_path("purelib"), sysconfig.get_path("platlib")})
    (site / "00_hqp_bench_test_deps.pth").write_text("\n".join(here) + "\n")
    for d in here:  # the dependencies' own .pth hooks (proxsuite's cmeel prefix), but not ours
        for pth in Path(d).glob("*.pth"):
            if not pth.name.startswith("__editable__"):
                (site / pth.name).write_text(pth.read_text())
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--quiet", "--no-deps", wheel],
         tmp, env)
    return venv_dir / "bin", wheel


def _use_from_another_folder(bindir: Path, folder: Path, env: dict) -> dict:
    """What a user does first with the installed copy, from a folder outside the checkout:
    where it is, ``list``, a first ``run`` (which builds the compiled core) and ``demo``."""
    folder.mkdir()
    where = _run([bindir / "python", "-c", "import hqp_bench, hqp_bench.resources as r; "
                  "print(hqp_bench.__file__); print(r.scenarios_dir()); print(r.checkout_root())"],
                 folder, env).stdout.split("\n")
    listed = _run([bindir / "hqp-bench", "list"], folder, env).stdout
    _run([bindir / "hqp-bench", "run", "swap3", "--set", "duration=0.2", "--quiet",
          "--out", folder / "runs"], folder, env)
    demo = _run([bindir / "hqp-bench", "demo"], folder, env).stdout
    return {"where": where, "list": listed, "demo": demo, "runs": folder / "runs"}


# Under xdist (``make test``) the job runs in the controlling process and leaves its result
# in the folder this variable names (set by conftest.py); the worker that runs the tests below
# reads it from there.
SHARED_RESULT_ENV = "HQP_BENCH_INSTALL_RESULT"
RESULT_FILE = "result.json"


class InstallJob:
    """The install and its first use, run in a background thread from the start of the session
    (``conftest.py``): the installed copy's first ``run`` builds its own compiled core (about
    20 s of one core, as on a user's machine), which then overlaps the rest of the suite instead
    of adding to it. Only subprocesses run in the thread, with the environment of the moment
    it starts; the tests below wait for it and check what it found (``result_folder``: also
    written there, as JSON, for a test in another process)."""

    def __init__(self, result_folder: str | None = None) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="hqp_bench_install_")
        self._env = dict(os.environ)
        self._result: tuple | None = None
        self._error: BaseException | None = None
        self._result_folder = result_folder
        self.waited = False  # a test asked for the result
        self._thread = threading.Thread(target=self._work, name="install-job", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        try:
            tmp = Path(self._tmp.name)
            bindir, wheel = _install(tmp, self._env)
            self._result = (bindir, wheel, _use_from_another_folder(bindir, tmp / "elsewhere",
                                                                      self._env))
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test that waits
            self._error = exc
        if self._result_folder is not None:
            _write_result(Path(self._result_folder), self._result, self._error)

    def result(self) -> tuple:
        self.waited = True
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._result

    def close(self) -> None:
        """At the session's end: if no test waited for the job (they were deselected, or the
        session stopped early), its subprocess is terminated rather than waited for."""
        if not self.waited:
            _cancel.set()
            for proc in list(_running):
                proc.terminate()
        self._thread.join()
        self._tmp.cleanup()


def _write_result(folder: Path, result: tuple | None, error: BaseException | None) -> None:
    """The job's result (or its error, as text) as JSON, written whole before it is named."""
    if error is not None:
        data = {"error": f"{type(error).__name__}: {error}"}
    else:
        bindir, wheel, used = result
        data = {"bindir": str(bindir), "wheel": str(wheel),
                "used": {k: (str(v) if isinstance(v, Path) else v) for k, v in used.items()}}
    part = folder / (RESULT_FILE + ".part")
    part.write_text(json.dumps(data))
    part.replace(folder / RESULT_FILE)


def _read_result(folder: Path, timeout: float = 900.0) -> tuple:
    """The result another process's job writes (see :func:`_write_result`), waited for."""
    path = folder / RESULT_FILE
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise AssertionError(f"the install job wrote no result to {path} in {timeout:.0f} s")
        time.sleep(0.5)
    data = json.loads(path.read_text())
    if "error" in data:
        raise AssertionError(f"the install job failed: {data['error']}")
    used = dict(data["used"])
    used["runs"] = Path(used["runs"])
    return Path(data["bindir"]), Path(data["wheel"]), used


_job: InstallJob | None = None


def start_install_job(result_folder: str | None = None) -> None:
    """Start the background install (called by conftest.py: once the session's tests are
    known, or under xdist before the workers start; ``result_folder``: also leave the result
    there, for the worker that runs the tests below)."""
    global _job
    if _job is None:
        _job = InstallJob(result_folder)


def stop_install_job() -> None:
    global _job
    if _job is not None:
        _job.close()
        _job = None


@pytest.fixture(scope="module")
def installed():
    """(the venv's bin folder, the wheel, what its first use from another folder gave)."""
    shared = os.environ.get(SHARED_RESULT_ENV)
    if shared:  # an xdist worker: the controller runs the job
        return _read_result(Path(shared))
    start_install_job()  # (already running when conftest.py started it)
    return _job.result()


def test_the_wheel_ships_the_whole_models_and_scenarios_trees(installed):
    _, wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in _shipped("models") | _shipped("scenarios"):
        assert f"hqp_bench/data/{rel}" in names, rel


def test_installed_copy_runs_from_another_folder(installed):
    _, _, used = installed
    where = used["where"]
    assert str(ROOT) not in where[0] and str(ROOT) not in where[1], where  # not the checkout
    assert where[2] == "None"
    first, _, rest = used["list"].partition("\n\n")  # the paper's scenarios, then the sections
    names = [line.split()[0] for line in first.splitlines() if line.strip()]
    assert sorted(names) == sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))
    listed = {line.split()[0] for line in rest.splitlines() if line.startswith("  ")}
    assert listed == {f"{p.parent.name}/{p.stem}" for p in (ROOT / "scenarios").glob("*/*.yaml")}
    assert (used["runs"] / "swap3.mcap").is_file()
    assert "solver failures       0" in used["demo"]
