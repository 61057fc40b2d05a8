"""Facts of the machine a run happens on, where more than one module needs them."""

from __future__ import annotations

import functools
import os
import statistics
import time


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@functools.cache
def _probe_model():
    """The Panda model and data the host probe steps (built once per process)."""
    import mujoco

    from hqp_bench.resources import models_dir

    model = mujoco.MjModel.from_xml_path(str(models_dir() / "panda.xml"))
    return model, mujoco.MjData(model)


def host_probe_us(blocks: int = 5, steps: int = 200) -> float:
    """The host's own speed at this moment: wall µs of one ``mj_step`` of the Panda model, the
    median of ``blocks`` blocks of ``steps`` steps (about 10 ms). A fixed workload, so that a
    slow run can be told from a slow moment of a shared machine (whose speed can halve for
    seconds with no steal time reported)."""
    import mujoco

    model, data = _probe_model()
    mujoco.mj_resetData(model, data)
    per_step = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        per_step.append((time.perf_counter() - t0) / steps)
    return float(statistics.median(per_step) * 1e6)


def loadavg_1min() -> float:
    """The host's 1-minute load average (NaN where the OS has none)."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return float("nan")


def host_state() -> dict:
    """What a recording keeps of the host just before its run (``meta["host"]``): the probe's
    µs per Panda ``mj_step`` (:func:`host_probe_us`), the 1-minute load average and the CPUs
    this process may use. A run's timings are read against these: a p99 of 4 ms with a probe
    twice its quiet value is the host's slow moment, not the controller's."""
    return {"probe_us": host_probe_us(), "loadavg_1min": loadavg_1min(),
            "usable_cpus": usable_cpus()}
