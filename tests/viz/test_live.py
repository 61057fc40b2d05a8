"""Live streaming of a run to Rerun (hqp_bench.viz.live; `hqp-bench run --view/--connect/--rrd`):
the stream into a file, the same blueprint as `hqp-bench view`, a viewer that goes away."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.runs import runner

from hqp_bench.viz import live

from hqp_bench.viz import view

from hqp_bench.io import record
from hqp_bench.cli.app import main
from test_view import _blueprint_views as _views  # tests/viz/ is on the path, as tests/ is for reference_hqp

RERUN = Path(sys.executable).with_name("rerun")
DURATION = 0.5  # s of swap3 (1,000 ticks)
BATCH = 100  # ticks per loop hand-off in these tests: 10 batches


def _rows(path: Path) -> tuple[dict[str, int], dict[str, list]]:
    """Temporal row counts and scalar values per entity, as Rerun reads the .rrd."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = defaultdict(int)
    values: dict[str, list] = defaultdict(list)
    for ch in RrdReader(path).stream():
        if ch.is_static:
            continue
        counts[ch.entity_path] += ch.num_rows
        rb = ch.to_record_batch()
        if "Scalars:scalars" in rb.schema.names:
            values[ch.entity_path] += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    return dict(counts), dict(values)


@pytest.fixture
def small_batches(monkeypatch):
    monkeypatch.setattr(runner, "BATCH_TICKS", BATCH)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """swap3 without any live stream: the trace a streamed run must reproduce exactly."""
    out = tmp_path_factory.mktemp("ref") / "swap3.mcap"
    return runner.run_scenario("swap3", out=out, duration=DURATION)


def test_stream_into_a_file(small_batches, reference, tmp_path):
    """--rrd: the run streamed batch by batch into an .rrd: plots every 10th tick with every
    largest step kept, the arm every 40th, the same blueprint as `hqp-bench view` of its MCAP,
    a complete full-rate MCAP, and a trace identical to a run without the stream."""
    rrd, mcap = tmp_path / "live.rrd", tmp_path / "swap3.mcap"
    res = runner.run_scenario("swap3", out=mcap, duration=DURATION, add_listeners=[live.live_listener(rrd=rrd)])
    assert res.live_error == ""
    tr = res.trace
    N = tr.n_ticks
    assert N == round(DURATION / tr.dt)
    for k in ("q", "tau", "beta"):  # listening never steers
        np.testing.assert_array_equal(getattr(tr, k), getattr(reference.trace, k))
    loaded = record.load(mcap)
    assert loaded.n_ticks == N and loaded.error == ""

    counts, values = _rows(rrd)
    b = "/runs/swap3"
    assert counts[f"{b}/torque/joint1"] == N // live.PLOT_EVERY
    assert counts[f"{b}/joints/q7"] == N // live.PLOT_EVERY
    # Δτ from tick 1: blocks 0..N/10-1, the first without tick 0
    assert counts[f"{b}/continuity/max_abs_dtau"] == N // live.PLOT_EVERY
    dtau = np.abs(np.diff(tr.tau, axis=0)).max(axis=1)
    blocks = [dtau[max(0, s - 1):s + live.PLOT_EVERY - 1].max()
              for s in range(0, N, live.PLOT_EVERY)]
    np.testing.assert_array_equal(values[f"{b}/continuity/max_abs_dtau"], blocks)
    assert max(values[f"{b}/continuity/max_abs_dtau"]) == dtau.max()
    assert counts[f"{b}/arm/link7"] == N // live.ARM_EVERY + 1  # and the final pose
    assert counts[f"{b}/ee_target"] == N // live.ARM_EVERY + 1
    assert counts[f"{b}/events"] == len(tr.events)

    offline = tmp_path / "offline.rrd"
    assert view.view_main([str(mcap)], str(offline)) == 0
    assert _views(rrd) == _views(offline)
    full, _ = _rows(offline)
    assert "continuity/max_abs_dtau" in " ".join(full)
    assert full[f"{b}/continuity/max_abs_dtau"] == N - 1  # the offline view: every tick


class _ClosingServer:
    """A TCP port where something accepts every connection and closes it at once: a viewer
    that went away (or never was one)."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.accepted = 0
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        self.sock.settimeout(0.1)
        while not self._stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            conn.close()

    def close(self) -> None:
        self._stop = True
        self.thread.join()
        self.sock.close()


def test_a_viewer_that_closes_the_connection_does_not_stop_the_run(small_batches, reference,
                                                                    tmp_path):
    server = _ClosingServer()
    try:
        mcap = tmp_path / "swap3.mcap"
        res = runner.run_scenario("swap3", out=mcap, duration=DURATION,
                                  add_listeners=[live.live_listener(
                                      connect=f"127.0.0.1:{server.port}", flush_timeout=0.5)])
    finally:
        server.close()
    assert server.accepted >= 1  # the stream did try
    assert res.trace.n_ticks == reference.trace.n_ticks and not res.trace.error
    np.testing.assert_array_equal(res.trace.tau, reference.trace.tau)
    loaded = record.load(mcap)
    assert loaded.n_ticks == res.trace.n_ticks and loaded.error == ""


def _port_closed(port: int) -> bool:
    """Nothing listens on the port any more (waiting up to 10 s for a killed process)."""
    for _ in range(100):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) != 0:
                return True
        time.sleep(0.1)
    return False


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_viewer_killed_mid_run(small_batches, reference, tmp_path, monkeypatch):
    """A real (headless) viewer receives the first batches, then is killed: the run goes on
    to its end and its MCAP is complete. Skipped where the viewer cannot run headless (it
    needs Mesa's software Vulkan driver)."""
    if not RERUN.exists():
        pytest.skip("no rerun executable")
    port = _free_port()
    # `rerun` is a launcher that starts the native viewer as its child: kill the whole group
    proc = subprocess.Popen([str(RERUN), "--bind", "127.0.0.1", "--port", str(port),
                             "--headless", "--hide-welcome-screen"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)

    def kill() -> None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()

    try:
        import rerun as rr

        for _ in range(300):  # up to a minute: a loaded machine starts it slowly
            if proc.poll() is not None:
                pytest.skip("the headless viewer does not run here (no Vulkan driver?)")
            try:
                rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/proxy").get_state()
                break
            except Exception:  # noqa: BLE001 - not up yet
                time.sleep(0.2)
        else:
            pytest.skip("the headless viewer did not come up")
        seen: list[int] = []
        gone: list[bool] = []
        on_batch = live.LiveStream.on_batch

        def kill_after_two(self, trace, stop, events):
            seen.append(stop)
            if len(seen) == 3:
                kill()
                gone.append(_port_closed(port))
            on_batch(self, trace, stop, events)

        monkeypatch.setattr(live.LiveStream, "on_batch", kill_after_two)
        mcap = tmp_path / "swap3.mcap"
        res = runner.run_scenario("swap3", out=mcap, duration=DURATION,
                                  add_listeners=[live.live_listener(
                                      connect=f"127.0.0.1:{port}", flush_timeout=0.5)])
    finally:
        kill()
    assert gone == [True]  # the viewer was really gone from the third batch on
    assert len(seen) == res.trace.n_ticks // BATCH  # batches kept coming after the kill
    assert res.trace.n_ticks == reference.trace.n_ticks and not res.trace.error
    np.testing.assert_array_equal(res.trace.tau, reference.trace.tau)
    loaded = record.load(mcap)
    assert loaded.n_ticks == res.trace.n_ticks and loaded.error == ""


def test_cli_run_rrd_and_bad_live_options(tmp_path, capsys):
    rrd, mcap = tmp_path / "out.rrd", tmp_path / "out.mcap"
    assert main(["run", "swap3", "--set", "duration=0.2", "--rrd", str(rrd), "--out", str(mcap),
                 "--quiet"]) == 0
    assert record.load(mcap).n_ticks == 400
    if shutil.which(str(RERUN)):
        done = subprocess.run([str(RERUN), "rrd", "verify", str(rrd)], capture_output=True,
                              text=True)
        assert done.returncode == 0, done.stderr
    capsys.readouterr()
    cases = [(["--rrd", str(tmp_path / "x.txt")], "--rrd"),
             (["--connect", "not an address"], "--connect"),
             (["--connect", "host:99999"], "--connect")]
    for extra, what in cases:
        assert main(["run", "swap3", "--set", "duration=0.1", "--out", str(tmp_path / "b"),
                     "--quiet", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1, err
    assert main(["run", "swap3", "joint_limit", "--rrd", str(rrd), "--quiet"]) == 2
    assert "one scenario" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()  # nothing ran


def test_grpc_url():
    assert live.grpc_url("9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert live.grpc_url(":9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert live.grpc_url("viewer.local:1234") == "rerun+http://viewer.local:1234/proxy"
    assert live.grpc_url("rerun+http://10.0.0.2:9876/proxy") == "rerun+http://10.0.0.2:9876/proxy"
    for bad in ("", "http://x", "a b:12", "70000"):
        with pytest.raises(ValueError, match="--connect"):
            live.grpc_url(bad)
