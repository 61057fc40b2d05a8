"""Session hooks: the install test's slow part starts as soon as the tests are known.

``make test`` runs the suite on every core (pytest-xdist, ``-n auto``). Then the controlling
process, which otherwise only waits for the workers, builds the compiled core once before they
start (else each worker would build it at the same time) and runs the install job, and the
worker that runs ``test_install.py`` reads its result from a file (:mod:`test_install`). Without
xdist the job runs in a thread of the session, and the first test that needs the core builds
it."""

import os
import shutil
import signal
import tempfile

import pytest

INSTALL_MODULE = "tests/test_install.py"


def _is_worker(config) -> bool:
    return hasattr(config, "workerinput")


def _distributed(config) -> bool:
    """This process is the controller of an xdist session (workers run the tests)."""
    return not _is_worker(config) and bool(getattr(config.option, "numprocesses", None))


def _install_module():
    import test_install  # (tests/ is on sys.path: rootdir-relative conftest)

    return test_install


def pytest_configure(config) -> None:
    """Any process of the session: SIGINT handled as in a plain Python process if it came in
    ignored. A suite started in the background by a non-interactive shell (``make test &``)
    starts with SIGINT ignored, and an ignored signal stays ignored in every process started
    from it, so the tests that interrupt a real ``hqp-bench`` process would see it run on to
    its end.

    xdist controller, before the workers start: the install job starts, leaving its result in
    a folder the workers learn through the environment (cancelled once they have collected,
    if none of them will run its tests), and the compiled core is built (or loaded) once."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if _is_worker(config):
        return
    if not _distributed(config) or config.option.collectonly:
        return
    folder = tempfile.mkdtemp(prefix="hqp_bench_install_result_")
    module = _install_module()
    os.environ[module.SHARED_RESULT_ENV] = folder
    config._hqp_install_result = folder
    module.start_install_job(result_folder=folder)
    from hqp_bench.kernels import build as core

    try:
        core.load()
    except core.CoreUnavailable:
        pass  # the tests that need it say so


def pytest_collection_finish(session) -> None:
    """Start the background install of ``test_install.py`` when any of its tests will run
    (its first ``run`` builds the installed copy's compiled core: it overlaps the suite); not
    for ``--collect-only``, which runs nothing, and not in an xdist worker (the controller
    runs it: :func:`pytest_configure`)."""
    if session.config.option.collectonly or _is_worker(session.config):
        return
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "start_install_job"):
            module.start_install_job()
            return


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node, ids) -> None:
    """xdist controller: a worker has collected (after deselection). Every worker collects the
    same tests: when the install tests are not among them, the install job is cancelled (once:
    stopping a stopped job does nothing)."""
    if getattr(node.config, "_hqp_install_result", None) is None:
        return
    if not any(i.startswith(INSTALL_MODULE + "::") for i in ids):
        _install_module().stop_install_job()


def pytest_sessionfinish(session) -> None:
    """The job ends with the session: waited for when a test used it, else cancelled."""
    if _is_worker(session.config):
        return
    folder = getattr(session.config, "_hqp_install_result", None)
    if folder is not None:
        _install_module().stop_install_job()
        shutil.rmtree(folder, ignore_errors=True)
        return
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "stop_install_job"):
            module.stop_install_job()
            return
