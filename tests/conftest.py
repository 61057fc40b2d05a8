"""Session hooks: the install test's slow part starts as soon as the tests are known.

``make test`` runs the suite on every core (pytest-xdist, ``-n auto``). Then the install job runs
in the controlling process, which otherwise only waits for the workers, and the worker that runs
``test_install.py`` reads its result from a file (:mod:`test_install`); without xdist it runs in
a thread of the session, as before."""

import os
import tempfile

import pytest

INSTALL_MODULE = "tests/test_install.py"


def _is_worker(config) -> bool:
    return hasattr(config, "workerinput")


def _distributed(config) -> bool:
    """This process is the controller of an xdist session (workers run the tests)."""
    return not _is_worker(config) and bool(getattr(config.option, "numprocesses", None))


def _install_module(config):
    import test_install  # (tests/ is on sys.path: rootdir-relative conftest)

    return test_install


def pytest_configure(config) -> None:
    """The xdist controller names a folder for the install job's result before the workers
    start (they inherit it through the environment)."""
    if _distributed(config) and not config.option.collectonly:
        folder = tempfile.mkdtemp(prefix="hqp_bench_install_result_")
        os.environ[_install_module(config).SHARED_RESULT_ENV] = folder
        config._hqp_install_result = folder


def pytest_collection_finish(session) -> None:
    """Start the background install of ``test_install.py`` when any of its tests will run
    (its first ``run`` builds the installed copy's compiled core: it overlaps the suite); not
    for ``--collect-only``, which runs nothing, and not in an xdist worker (the controller
    runs it, below)."""
    if session.config.option.collectonly or _is_worker(session.config):
        return
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "start_install_job"):
            module.start_install_job()
            return


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node, ids) -> None:
    """xdist controller: a worker has collected (after deselection); when the install tests are
    among its tests, the install job starts here and writes its result to the shared folder."""
    folder = getattr(node.config, "_hqp_install_result", None)
    if folder and any(i.startswith(INSTALL_MODULE + "::") for i in ids):
        _install_module(node.config).start_install_job(result_folder=folder)


def pytest_sessionfinish(session) -> None:
    """The job ends with the session: waited for when a test used it, else cancelled."""
    if _is_worker(session.config):
        return
    folder = getattr(session.config, "_hqp_install_result", None)
    if folder is not None:
        _install_module(session.config).stop_install_job()
        import shutil

        shutil.rmtree(folder, ignore_errors=True)
        return
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "stop_install_job"):
            module.stop_install_job()
            return
