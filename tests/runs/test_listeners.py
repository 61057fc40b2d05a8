"""The loop's listeners: the hand-off protocol, the shared-memory trace and the MCAP recorder
in a child process (same file as in-process recording; always finished)."""

import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.io.record import load
from hqp_bench.runs.runner import run_scenario
from hqp_bench.runs.sim import BATCH_TICKS
from hqp_bench.signals.trace import Trace

ROOT = Path(__file__).resolve().parents[2]


def _records(path: Path) -> tuple[list, dict]:
    """Every message (topic, log time, sequence, bytes) in file order, and the metadata."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [(ch.topic, m.log_time, m.sequence, m.data)
                for _, ch, m in reader.iter_messages(log_time_order=False)]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    for rec in meta.values():
        rec.pop("created_utc", None)
        rec.pop("finished_utc", None)
    return msgs, meta


def _shared_copy(tr: Trace) -> Trace:
    out = Trace(joint_names=tr.joint_names, task_names=tr.task_names, capacity=tr.n_ticks,
                dt=tr.dt, shared=True)
    for key, val in tr.__dict__.items():
        if isinstance(val, np.ndarray) and val.shape[:1] == (tr.n_ticks,):
            getattr(out, key)[...] = val
    out.stacks, out.events, out.n_ticks = list(tr.stacks), list(tr.events), tr.n_ticks
    return out


def test_recorder_process_writes_the_same_file_as_in_process(tmp_path):
    from hqp_bench.runs.listeners import ProcessListener
    from hqp_bench.io.record import McapRecorder, provenance

    run = run_scenario("swap3", record=False, duration=2.3)
    tr = _shared_copy(run.trace)
    prov, meta = provenance(), {"scenario": "swap3 text", "realtime": False}
    files = {}
    for how in ("process", "thread"):
        path = files[how] = tmp_path / f"{how}.mcap"
        lst = (ProcessListener(McapRecorder, path, meta=meta, provenance=prov) if how == "process"
               else McapRecorder(path, meta=meta, provenance=prov))
        lst.start(tr)
        for a, b in ((0, 2000), (2000, 4000), (4000, 4600)):
            tr.n_ticks = b
            lst.rows(tr, a, b)
        lst.close(tr, False, "")
    ma, meta_a = _records(files["process"])
    mb, meta_b = _records(files["thread"])
    assert len(ma) > 2 * 4600 and ma == mb
    assert meta_a == meta_b
    np.testing.assert_array_equal(load(files["process"]).tau, run.trace.tau)


class _Spy:
    def __init__(self) -> None:
        self.calls: list = []

    def start(self, trace: Trace) -> None:
        self.calls.append(("start", trace.n_ticks))

    def rows(self, trace: Trace, start: int, stop: int) -> None:
        assert trace.n_ticks == stop
        assert np.isfinite(trace.q[start:stop]).all() and np.isfinite(trace.ee_pos[start:stop]).all()
        assert all(e.t <= trace.t[stop - 1] for e in trace.events)
        assert max(trace.stack_id[:stop]) < len(trace.stacks)
        self.calls.append(("rows", start, stop))

    def close(self, trace: Trace, interrupted: bool, error: str) -> None:
        self.calls.append(("close", trace.n_ticks, interrupted, error))


def test_listeners_get_every_row_once_in_order():
    spy = _Spy()
    res = run_scenario("swap3", record=False, duration=2.3, listeners=[spy])
    bounds = list(range(0, 4600, BATCH_TICKS)) + [4600]
    assert len(bounds) > 3  # several batches and a partial last one
    assert spy.calls == [("start", 0)] + [("rows", a, b) for a, b in zip(bounds, bounds[1:])] \
        + [("close", 4600, False, "")]
    assert res.trace.n_ticks == 4600


def test_a_shared_trace_pickles_as_plain_arrays():
    tr = Trace(joint_names=["a", "b"], task_names=["x"], capacity=5, dt=0.5e-3, shared=True)
    tr.q[:] = np.arange(10.0).reshape(5, 2)
    tr.deadline_missed[2] = True
    tr.n_ticks = 5
    other = pickle.loads(pickle.dumps(tr.truncated()))
    np.testing.assert_array_equal(other.q, tr.q)
    assert other.deadline_missed.tolist() == [False, False, True, False, False]
    other.q[0, 0] = 99.0  # its own memory
    assert tr.q[0, 0] == 0.0


def test_a_recorder_that_cannot_start_fails_before_the_loop(tmp_path, monkeypatch):
    (tmp_path / "x.mcap").mkdir()
    with pytest.raises(OSError, match="x.mcap: the recording is a folder"):  # checked first
        run_scenario("swap3", out=tmp_path / "x.mcap", duration=0.01)
    # a recorder that fails in its process (past the runner's check) still fails before the loop
    import hqp_bench.runs.runner as runner

    monkeypatch.setattr(runner, "check_output_file", lambda *a, **k: None)
    with pytest.raises(RuntimeError, match="could not start: OutputPlaceError"):
        run_scenario("swap3", out=tmp_path / "x.mcap", duration=0.01)


_KILLED_RUN = """
import sys
from hqp_bench.runs.runner import run_scenario
from hqp_bench.runs.sim import BATCH_TICKS
run_scenario("swap3", out=sys.argv[1], duration=30.0)
"""


def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except FileNotFoundError:  # renamed to its name in the meantime
        return 0


def _wait_for_batch(path: Path, proc: subprocess.Popen) -> None:
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        # the recording is written under a temporary name until it is finished (record.py)
        if any(_size(p) > 50_000 for p in path.parent.glob(f"{path.name}.partial-*")):
            return
        time.sleep(0.2)
    raise AssertionError("no batch was written")


def test_killed_run_leaves_a_finished_recording(tmp_path):
    """SIGKILL of the run: its recorder process sees the pipe close and finishes the file."""
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(out)], cwd=ROOT)
    _wait_for_batch(out, proc)
    proc.kill()
    proc.wait()
    deadline = time.time() + 60
    tr = None
    while time.time() < deadline:
        if not out.exists():  # the recorder renames its temporary file when it has finished
            time.sleep(0.2)
            continue
        tr = load(out)
        if "not finished" not in tr.error and "truncated" not in tr.error:
            break
        time.sleep(0.2)
    assert tr is not None and tr.interrupted, tr.error
    assert "ended without closing" in tr.error
    assert BATCH_TICKS <= tr.n_ticks < 60000


def test_sigterm_mid_run_leaves_a_readable_recording(tmp_path):
    out = tmp_path / "term.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "hqp_bench.cli", "run", "swap3", "--quiet",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    _wait_for_batch(out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    tr = load(out)
    assert tr.interrupted and not tr.error.startswith("recording was not finished")
    assert BATCH_TICKS <= tr.n_ticks < 60000
    assert any(e.kind == "transition_start" for e in tr.events)
