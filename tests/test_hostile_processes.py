"""Hostile faults of whole processes (issue 33): signals (no traceback; an interrupted run
exits 130 with its recording kept) and sweep process faults (a killed sweep or worker, a variant
that kills its worker, a torn journal line: nothing recorded lost, no hang).

The other families of the issue (model files, YAML, numbers, recordings, outputs, special files,
messages) are in ``test_hostile.py``; these start ``hqp-bench`` processes and signal or kill them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_hostile import SWAP3


# ============================================================================ 6. signals
def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except FileNotFoundError:  # renamed to its name in the meantime
        return 0


def _wait_for(pred, timeout: float = 120, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _default_signals() -> None:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # not nohup's or a shell's SIG_IGN
        signal.signal(sig, signal.SIG_DFL)


def _popen(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hqp_bench.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals, **kw)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_stops_the_whole_experiments_batch(tmp_path, sig):
    import signal

    from hqp_bench.io.record import load

    out = tmp_path / "logs"
    proc = _popen("experiments", "--out", str(out), "--quiet")
    _wait_for(lambda: any(_size(p) > 50_000 for p in out.glob("*.partial-*")),
              what="the first recording")
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    recs = sorted(out.glob("*.mcap"))
    assert [p.name for p in recs] == ["joint_limit.mcap"]  # the batch stopped in its first run
    assert load(recs[0]).interrupted
    assert not (out / "summary.md").exists()
    assert not list(out.glob("*.partial-*"))


@pytest.mark.parametrize("delay", [0.25, 0.5, 0.9])
def test_ctrl_c_during_start_up_is_no_traceback(delay):
    """Ctrl-C while hqp-bench imports (its first second). Before that is the interpreter's own
    start-up (site, ~50 ms), where Python prints its own fatal error: not ours to catch."""
    import signal

    proc = _popen("validate", "swap3")
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    # 0: it had already finished; -SIGINT: ended by the signal itself, which a shell reports
    # as 130 too (an extension module being loaded then has SIGINT at its default)
    assert proc.returncode in (130, 0, -signal.SIGINT), (proc.returncode, err)
    assert len(err.splitlines()) <= 1, err
    if proc.returncode == 130:
        assert err.strip().endswith("interrupted")


def test_sighup_mid_run_is_an_interrupt_with_the_recording_kept(tmp_path):
    import signal

    from hqp_bench.io.record import load

    out = tmp_path / "hup.mcap"
    proc = _popen("run", "swap3", "--quiet", "--out", str(out))
    _wait_for(lambda: any(_size(p) > 50_000 for p in tmp_path.glob("hup.mcap.partial-*")),
              what="a batch")
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert load(out).interrupted


def test_held_interrupts_finish_the_block_then_interrupt():
    import signal

    from hqp_bench.exits import held_interrupts

    done = []
    with pytest.raises(KeyboardInterrupt):
        with held_interrupts() as got:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            done.append("wrote")
    assert done == ["wrote"] and got == [signal.SIGTERM]
    assert signal.getsignal(signal.SIGTERM) is not None


def _campaign(tmp_path, n: int, duration: float, workers: int = 2):
    from hqp_bench.runs.sweep.spec import Campaign, Axis, expand, validate

    camp = Campaign(scenario=SWAP3, workers=workers, record="none")
    vals = [50.0 + k for k in range(n)]
    camp.grid.append(Axis("tasks.T2.kp", vals, [str(v) for v in vals]))
    camp.sets.append(f"duration={duration}")
    variants = expand(camp)
    validate(camp, variants)
    return camp, variants


def test_a_sigterm_while_the_sweep_writes_its_outputs_still_writes_them(tmp_path, monkeypatch):
    import signal

    from hqp_bench.runs.sweep import summary
    from hqp_bench.runs.sweep.main import run_campaign

    camp, variants = _campaign(tmp_path, 2, 0.05)
    orig = summary.write_summary

    def write_summary(*a, **kw):
        os.kill(os.getpid(), signal.SIGTERM)  # as the outputs are being written
        time.sleep(0.05)
        return orig(*a, **kw)

    monkeypatch.setattr(summary, "write_summary", write_summary)
    out = tmp_path / "sw"
    assert run_campaign(camp, variants, out, quiet=True) == 130
    for name in ("results.csv", "results.json", "summary.md", "rows.jsonl"):
        assert (out / name).is_file(), name
    assert (out / "results.csv").read_text().count("\n") == 3  # header + both variants


# ============================================================================ 7. sweep process faults
def _pool_workers(pid: int) -> list[int]:
    import psutil

    out = []
    for c in psutil.Process(pid).children(recursive=True):
        try:
            if "spawn_main" in " ".join(c.cmdline()):
                out.append(c.pid)
        except psutil.Error:  # ended meanwhile
            pass
    return out


def test_kill_9_of_the_sweep_ends_its_workers(tmp_path):
    import psutil

    proc = _popen("sweep", "swap3", "--grid", "tasks.T2.kp=50,60,70,80", "--set", "duration=20",
                  "--workers", "2", "--record", "none", "--quiet", "--out", str(tmp_path / "o"))
    workers: list[int] = []

    def started() -> bool:
        workers[:] = _pool_workers(proc.pid)
        return len(workers) >= 2

    _wait_for(started, what="the pool's workers")
    proc.kill()
    proc.wait()
    def alive(pid: int) -> bool:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    _wait_for(lambda: not any(alive(w) for w in workers), timeout=15, what="the workers to end")


def test_kill_9_of_one_worker_fails_no_variant_that_had_not_started(tmp_path):
    import csv

    from hqp_bench.runs.sweep import engines, worker

    out = tmp_path / "o"
    proc = _popen("sweep", "swap3", "--grid", "tasks.T2.kp=50,60,70,80,90,100", "--set",
                  "duration=4", "--workers", "2", "--record", "none", "--quiet", "--out", str(out))
    _wait_for(lambda: len(_pool_workers(proc.pid)) >= 2, what="the pool's workers")
    time.sleep(1.0)  # the first variants are running
    # kill a worker that is alive now (the list is read again: one read earlier may be gone)
    killed = False
    while not killed and proc.poll() is None:
        for pid in _pool_workers(proc.pid):
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                continue
            killed = True
            break
    finished = out / "rows.jsonl"
    done = len(finished.read_text().splitlines()) if finished.exists() else 0
    assert killed and done < 6, f"the sweep ended ({done} rows) before a worker could be killed"
    _, err = proc.communicate(timeout=300)
    assert "Traceback" not in err, err
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    # the variant(s) the dead worker (or the pool it broke) was running ran again: none failed
    assert [r["status"] for r in rows] == ["ok"] * 6, [(r["status"], r["error"]) for r in rows]
    assert proc.returncode == 0
    assert engines.WORKER_DEATH_RETRIES >= 1 and callable(worker.run_announced)


def test_a_variant_that_kills_its_worker_every_time_fails_alone(tmp_path):
    from hqp_bench.runs.sweep import engines

    tasks = [{"hash": "a", "die": False}, {"hash": "b", "die": True}, {"hash": "c", "die": False}]
    rows = list(engines.processes(tasks, 1, run=_maybe_die))
    by = {r["hash"]: r for r in rows}
    assert by["a"]["status"] == "ok" and by["c"]["status"] == "ok"
    assert by["b"]["status"] == "failed" and "died 2 times" in by["b"]["error"]


def _maybe_die(task: dict) -> dict:
    from hqp_bench.runs.sweep import worker

    worker.announce(task)
    if task["die"]:
        os.kill(os.getpid(), 9)
    return {"hash": task["hash"], "status": "ok"}


def test_a_torn_last_journal_line_is_cut_before_the_next_row(tmp_path):
    import json

    from hqp_bench.runs.sweep import results

    j = tmp_path / results.JOURNAL
    good = [json.dumps({"hash": h, "status": "ok"}) for h in ("a", "b")]
    j.write_text("\n".join(good) + "\n" + '{"hash": "c", "stat')  # killed mid-write
    journal = results.Journal(tmp_path)
    journal.add({"hash": "c", "status": "ok"})
    journal.close()
    assert j.read_text().endswith("\n")
    assert sorted(results.read_journal(tmp_path)) == ["a", "b", "c"]
    assert len(j.read_text().splitlines()) == 3
    assert results.drop_torn_tail(j) == 0  # a whole file is left alone
