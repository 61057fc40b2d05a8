"""Session hooks: the install test's slow part starts as soon as the tests are known."""


def pytest_collection_finish(session) -> None:
    """Start the background install of ``test_install.py`` when any of its tests will run
    (its first ``run`` builds the installed copy's compiled core: it overlaps the suite); not
    for ``--collect-only``, which runs nothing."""
    if session.config.option.collectonly:
        return
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "start_install_job"):
            module.start_install_job()
            return


def pytest_sessionfinish(session) -> None:
    for item in getattr(session, "items", ()):
        module = getattr(item, "module", None)
        if module is not None and hasattr(module, "stop_install_job"):
            module.stop_install_job()
            return
