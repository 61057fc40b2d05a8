"""MCAP recording: round trip, ROS 2 decoding, interruption, bad inputs (hqp_bench.io.record)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from hqp_bench.io import record, schema
from hqp_bench.control.controller import Event
from hqp_bench.signals.trace import Trace

ROOT = Path(__file__).resolve().parents[2]
ARRAYS = ["q", "qd", "tau", "tau_applied", "solve_time", "beta", "task_error", "ee_pos", "ee_quat",
          "ee_target", "ee_target_quat", "manipulability", "min_obstacle_distance"]
EXACT = ["n_qp", "status", "saturated", "fallback", "stack_id"]


@pytest.fixture(scope="module")
def reach() -> Trace:
    from hqp_bench.runs.demo import reach_demo

    return reach_demo(duration=0.5)


@pytest.fixture(scope="module")
def transition() -> Trace:
    """0.3 s: posture inserted under the EE task at 0.05 s (0.1 s), removed at 0.2 s (0.05 s)."""
    from hqp_bench.control.controller import Controller
    from hqp_bench.model.plant import MujocoPlant
    from hqp_bench.model.robot import RobotModel
    from hqp_bench.runs.sim import run
    from hqp_bench.tasks import FrameTask, PostureTask
    from hqp_bench.trajectory import Quintic

    robot = RobotModel.from_xml()
    ee = FrameTask("ee", kp=400.0, trajectory=Quintic((0.05, 0.0, 0.0), 0.0, 0.3))
    c = Controller(robot, [ee, PostureTask("posture", kp=100.0)], ["ee"])
    c.insert("posture", 1, 0.05, 0.1)
    c.remove("posture", 0.2, 0.05)
    tr = run(MujocoPlant(), c, 0.3, ee_task="ee")
    assert len(tr.stacks) == 2 and len(tr.events) >= 4
    return tr


def _assert_same(a: Trace, b: Trace) -> None:
    assert b.n_ticks == a.n_ticks
    assert b.joint_names == a.joint_names and b.task_names == a.task_names and b.dt == a.dt
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-9)
    for k in ARRAYS:
        x, y = getattr(a, k)[: a.n_ticks], getattr(b, k)
        assert x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=True), f"{k} differs"
    for k in EXACT:
        assert np.array_equal(getattr(a, k)[: a.n_ticks], getattr(b, k)), f"{k} differs"
    assert b.stacks == a.stacks
    assert [(e.kind, e.detail) for e in b.events] == [(e.kind, e.detail) for e in a.events]
    np.testing.assert_allclose([e.t for e in b.events], [e.t for e in a.events], atol=1e-9)


def _decoded(path: Path, topics=None) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages(topics=topics):
            out.setdefault(channel.topic, []).append((schema.name, message, msg))
    return out


# ----------------------------------------------------------------------------- round trip
def test_write_then_load_is_exact(reach, tmp_path):
    meta = {"scenario": "name: reach\nduration: 0.5\n", "seed": 3, "obstacles": [[0.4, 0, 0.3]],
            "gains": {"kp": np.float64(400.0)}, "arr": np.arange(3)}
    path = record.write_mcap(reach, tmp_path / "run.mcap", meta=meta)
    assert path == tmp_path / "run.mcap" and path.stat().st_size > 0
    tr = record.load(path)
    _assert_same(reach, tr)
    # q, qd, tau bit for bit (not just equal as floats)
    for k in ("q", "qd", "tau"):
        assert getattr(tr, k).tobytes() == getattr(reach, k)[: reach.n_ticks].tobytes()
    assert tr.meta == {"scenario": meta["scenario"], "seed": 3, "obstacles": [[0.4, 0, 0.3]],
                       "gains": {"kp": 400.0}, "arr": [0, 1, 2]}
    assert tr.error == "" and tr.interrupted is False
    assert tr.column("ee").shape == (reach.n_ticks,)


def test_transition_round_trip(transition, tmp_path):
    path = record.write_mcap(transition, tmp_path / "tr.mcap")
    tr = record.load(path)
    _assert_same(transition, tr)
    # posture is NaN before its insertion and after its removal, finite in between
    col = tr.task_names.index("posture")
    assert np.isnan(tr.beta[0, col]) and np.isnan(tr.beta[-1, col])
    assert np.isfinite(tr.beta[tr.n_ticks // 2, col])
    assert {e.kind for e in tr.events} >= {"transition_start", "transition_end",
                                           "task_inserted", "task_removed"}


def test_message_counts_and_stamps(reach, tmp_path):
    from mcap.reader import make_reader

    path = record.write_mcap(reach, tmp_path / "run.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        assert reader.get_header().profile == "ros2"
        js = [m for _, _, m in reader.iter_messages(topics=[record.TOPIC_JOINT_STATES])]
        schemas = {s.name: s for s in summary.schemas.values()}
        chunks = summary.chunk_indexes
    n = reach.n_ticks
    assert counts[record.TOPIC_JOINT_STATES] == n
    assert counts[record.TOPIC_STATUS] == n
    assert counts[record.TOPIC_EE_POSE] == n
    assert counts[record.TOPIC_EE_TARGET] == np.isfinite(reach.ee_target).all(1).sum() == n
    assert counts.get(record.TOPIC_EVENTS, 0) == len(reach.events)
    log_times = np.array([m.log_time for m in js])
    assert np.all(np.diff(log_times) == round(reach.dt * 1e9))  # 2 kHz, simulated time
    assert [m.sequence for m in js] == list(range(n))
    assert all(c.compression == "zstd" for c in chunks)
    assert all(s.encoding == "ros2msg" for s in schemas.values())
    text = schemas["hqp_bench_msgs/msg/ControllerStatus"].data.decode()
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    assert "=" * 80 in text


def test_decodes_with_mcap_ros2(transition, tmp_path):
    tr = transition
    path = record.write_mcap(tr, tmp_path / "tr.mcap")
    msgs = _decoded(path)
    n = tr.n_ticks
    assert len(msgs[record.TOPIC_JOINT_STATES]) == n
    for i in (0, n // 3, n - 1):
        name, message, js = msgs[record.TOPIC_JOINT_STATES][i]
        assert name == "sensor_msgs/msg/JointState"
        assert js.name == tr.joint_names
        assert list(js.position) == tr.q[i].tolist()
        assert list(js.velocity) == tr.qd[i].tolist()
        assert list(js.effort) == tr.tau[i].tolist()
        ns = js.header.stamp.sec * 10**9 + js.header.stamp.nanosec
        assert ns == message.log_time == round(tr.t[i] * 1e9)
        assert js.header.frame_id == "world"

        _, _, st = msgs[record.TOPIC_STATUS][i]
        stack = list(tr.stacks[tr.stack_id[i]])
        assert st.tasks[: st.stack_size] == stack
        cols = [tr.task_names.index(t) for t in st.tasks]
        np.testing.assert_array_equal(st.activation, tr.beta[i, cols])
        np.testing.assert_array_equal(st.task_error, tr.task_error[i, cols])
        assert st.n_qp == tr.n_qp[i] and st.status == tr.status[i]
        assert st.solve_time == tr.solve_time[i]
        assert st.manipulability == tr.manipulability[i]
        assert math.isnan(st.min_obstacle_distance)  # no obstacles in this run
        assert st.fallback == bool(tr.fallback[i]) and st.saturated == bool(tr.saturated[i])
        assert list(st.effort_applied) == tr.tau_applied[i].tolist()

        _, _, pose = msgs[record.TOPIC_EE_POSE][i]
        p, o = pose.pose.position, pose.pose.orientation
        assert [p.x, p.y, p.z] == tr.ee_pos[i].tolist()
        assert [o.w, o.x, o.y, o.z] == tr.ee_quat[i].tolist()
        _, _, tgt = msgs[record.TOPIC_EE_TARGET][i]
        assert [tgt.pose.position.x, tgt.pose.position.y, tgt.pose.position.z] == \
            tr.ee_target[i].tolist()
        assert [tgt.pose.orientation.w, tgt.pose.orientation.x, tgt.pose.orientation.y,
                tgt.pose.orientation.z] == tr.ee_target_quat[i].tolist()
    # during the insertion, posture is in use but not yet in the structural stack: appended
    mid = int(round(0.1 / tr.dt))
    _, _, st = msgs[record.TOPIC_STATUS][mid]
    assert st.tasks == ["ee", "posture"] and st.stack_size == 1
    assert 0.0 < st.activation[1] < 1.0
    evs = [m for _, _, m in msgs[record.TOPIC_EVENTS]]
    assert [(e.kind, e.detail) for e in evs] == [(e.kind, e.detail) for e in tr.events]


def test_cdr_bytes_match_mcap_ros2_encoder():
    from mcap_ros2._dynamic import serialize_dynamic

    name = "hqp_bench_msgs/msg/ControllerStatus"
    enc = serialize_dynamic(name, record.SCHEMAS[name])[name]
    theirs = enc(dict(header=dict(stamp=dict(sec=1, nanosec=5), frame_id="world"),
                      tasks=["ee", "posture", "x"], stack_size=2,
                      activation=[1.0, 0.5, 0.25], task_error=[0.1, 0.2, 0.3], n_qp=3,
                      solve_time=1e-4, status=2, fallback=True, saturated=False,
                      deadline_missed=True, manipulability=0.3, min_obstacle_distance=0.7,
                      effort_applied=[1.5] * 7, loop_time=2e-4))
    lay = schema.status_layout(["ee", "posture", "x"], 2, 7)
    values = {"sec": [1], "nanosec": [5], "activation": [[1.0, 0.5, 0.25]],
              "task_error": [[0.1, 0.2, 0.3]], "n_qp": [3], "solve_time": [1e-4],
              "status": [2], "fallback": [1], "saturated": [0], "deadline_missed": [1],
              "manipulability": [0.3], "min_obstacle_distance": [0.7],
              "effort_applied": [[1.5] * 7], "loop_time": [2e-4]}
    ours = lay.fill(1, values).tobytes()
    assert ours == theirs
    # Files written before the deadline_missed field existed have the same layout (the byte
    # sat in padding), so they load with deadline_missed = False.
    old_schema = record.SCHEMAS[name].replace("bool deadline_missed\n", "")
    old = serialize_dynamic(name, old_schema)[name](
        dict(header=dict(stamp=dict(sec=1, nanosec=5), frame_id="world"),
             tasks=["ee", "posture", "x"], stack_size=2, activation=[1.0, 0.5, 0.25],
             task_error=[0.1, 0.2, 0.3], n_qp=3, solve_time=1e-4, status=2, fallback=True,
             saturated=False, manipulability=0.3, min_obstacle_distance=0.7,
             effort_applied=[1.5] * 7, loop_time=2e-4))
    assert old == lay.fill(1, {**values, "deadline_missed": [0]}).tobytes()

    name = "sensor_msgs/msg/JointState"
    enc = serialize_dynamic(name, record.SCHEMAS[name])[name]
    theirs = enc(dict(header=dict(stamp=dict(sec=7, nanosec=500000), frame_id="world"),
                      name=["a", "bb", "ccc"], position=[1.0, 2.0, 3.0],
                      velocity=[4.0, 5.0, 6.0], effort=[7.0, 8.0, 9.0]))
    lay = schema.joint_state_layout(["a", "bb", "ccc"])
    ours = lay.fill(1, {"sec": [7], "nanosec": [500000], "position": [[1.0, 2.0, 3.0]],
                        "velocity": [[4.0, 5.0, 6.0]], "effort": [[7.0, 8.0, 9.0]]}).tobytes()
    assert ours == theirs


def test_metadata_record(reach, tmp_path):
    from mcap.reader import make_reader

    import hqp_bench

    path = record.write_mcap(reach, tmp_path / "run.mcap", meta={"scenario": "a: 1\n"})
    with open(path, "rb") as f:
        md = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    rec = md["hqp_bench"]
    assert rec["hqp_bench_version"] == hqp_bench.__version__
    assert rec["mujoco_version"] and "git_commit" in rec and "proxsuite_version" in rec
    assert json.loads(rec["command_line"]) == sys.argv
    assert json.loads(rec["joint_names"]) == reach.joint_names
    assert json.loads(rec["task_names"]) == reach.task_names
    assert float(rec["dt"]) == reach.dt
    assert rec["scenario"] == "a: 1\n"
    run = md["hqp_bench.run"]
    assert int(run["n_ticks"]) == reach.n_ticks
    assert json.loads(run["stacks"]) == [list(s) for s in reach.stacks]
    # a meta key that clashes with the record's own keys is kept apart
    path = record.write_mcap(reach, tmp_path / "clash.mcap", meta={"dt": "not mine"})
    tr = record.load(path)
    assert tr.meta == {"dt": "not mine"} and tr.dt == reach.dt


# ----------------------------------------------------------------------------- batches
@pytest.mark.parametrize("background", [False, True])
def test_recorder_in_batches_equals_write_mcap(transition, tmp_path, background):
    tr = transition
    with record.McapRecorder.for_trace(tmp_path / "b.mcap", tr, background=background) as rec:
        for a in range(0, tr.n_ticks, 137):
            rec.write_ticks(tr, a, min(a + 137, tr.n_ticks))
        rec.finish(tr)
    assert rec.finished
    _assert_same(tr, record.load(tmp_path / "b.mcap"))
    with pytest.raises(RuntimeError, match="already finished"):
        rec.write_ticks(tr, 0, 1)
    rec.finish()  # idempotent


def test_live_feeding_with_growing_trace(transition, tmp_path):
    """The loop feeds the rows recorded so far (n_ticks grows) and the events as they come."""
    src = transition
    live = Trace(joint_names=src.joint_names, task_names=src.task_names, capacity=src.n_ticks,
                 dt=src.dt)
    live.stacks = list(src.stacks)
    events: list[Event] = []
    with record.recording(tmp_path / "live.mcap") as rec:
        for i in range(src.n_ticks):
            for k, v in src.__dict__.items():
                if isinstance(v, np.ndarray) and v.shape[:1] == (src.n_ticks,):
                    getattr(live, k)[i] = v[i]
            live.n_ticks = i + 1
            events.extend(e for e in src.events if abs(e.t - src.t[i]) < 1e-12)
            if (i + 1) % 100 == 0:
                rec.write_ticks(live, events=events)
        live.events = events
        rec.finish(live)
    _assert_same(src, record.load(tmp_path / "live.mcap"))


# ----------------------------------------------------------------------------- interruption
def test_exception_inside_recording_leaves_readable_file(reach, tmp_path):
    path = tmp_path / "boom.mcap"
    half = reach.n_ticks // 2
    with pytest.raises(RuntimeError, match="boom"):
        with record.recording(path, {"scenario": "x"}) as rec:
            rec.write_ticks(reach, 0, half)
            raise RuntimeError("boom")
    tr = record.load(path)
    assert tr.n_ticks == half
    assert np.array_equal(tr.q, reach.q[:half])
    assert "boom" in tr.error and tr.meta == {"scenario": "x"}
    assert len(_decoded(path, [record.TOPIC_JOINT_STATES])[record.TOPIC_JOINT_STATES]) == half


def test_keyboard_interrupt_marks_run_interrupted(reach, tmp_path):
    path = tmp_path / "ki.mcap"
    with pytest.raises(KeyboardInterrupt):
        with record.McapRecorder(path) as rec:
            rec.write_ticks(reach, 0, 300)
            raise KeyboardInterrupt
    tr = record.load(path)
    assert tr.n_ticks == 300 and tr.interrupted


_WRITER_SCRIPT = textwrap.dedent("""
    import os, signal, sys, threading, time
    import numpy as np
    from hqp_bench.io.record import recording
    from hqp_bench.signals.trace import Trace

    if sys.argv[2] == "TERM":  # what the runner does: turn SIGTERM into an exception
        def _term(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, _term)
    N = 40_000
    tr = Trace(joint_names=[f"joint{i}" for i in range(1, 8)], task_names=["ee", "posture"],
               capacity=N, dt=0.0005)
    rng = np.random.default_rng(0)
    tr.t[:] = np.arange(N) * 0.0005
    for k in ("q", "qd", "tau", "tau_applied", "ee_pos", "ee_target"):
        getattr(tr, k)[:] = rng.standard_normal(getattr(tr, k).shape)
    tr.ee_quat[:] = [1.0, 0.0, 0.0, 0.0]
    tr.beta[:] = 1.0
    tr.task_error[:] = 0.0
    tr.solve_time[:] = 1e-4
    tr.stacks = [("ee", "posture")]
    tr.n_ticks = N
    with recording(sys.argv[1], {"scenario": "subprocess"}) as rec:
        for a in range(0, N, 200):
            if sys.argv[2] == "IN_BATCH" and a == 1000:
                # the signal arrives while a large batch (~0.3 s) is being written
                threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()
                rec.write_ticks(tr, a, a + 20_000)
                print("in-batch signal not delivered", file=sys.stderr)
                break
            rec.write_ticks(tr, a, a + 200)
            print(a + 200, flush=True)
            time.sleep(0.002)
""")


def _run_writer(path: Path, mode: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", _WRITER_SCRIPT, str(path), mode],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize("sig", ["INT", "TERM"])
def test_signal_during_batched_writing_leaves_readable_file(tmp_path, sig):
    path = tmp_path / "sig.mcap"
    proc = _run_writer(path, sig)
    written = 0
    try:
        deadline = time.monotonic() + 30
        while written < 1000 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            written = int(line)
        assert written >= 1000, proc.stderr.read()
        proc.send_signal(signal.SIGINT if sig == "INT" else signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    last = max([written] + [int(x) for x in out.split()])
    tr = record.load(path)
    # whole batches only (a signal during a batch is held back until the batch is in); the
    # batch after the last count printed may be in too: the signal can arrive between a
    # batch's write and the print of its count
    assert tr.interrupted and tr.n_ticks in (last, last + 200)
    assert tr.meta == {"scenario": "subprocess"}
    js = _decoded(path, [record.TOPIC_JOINT_STATES])[record.TOPIC_JOINT_STATES]
    assert len(js) == tr.n_ticks
    assert list(js[-1][2].position) == tr.q[-1].tolist()


def test_signal_inside_a_batch_is_held_until_the_batch_is_written(tmp_path):
    path = tmp_path / "inbatch.mcap"
    proc = _run_writer(path, "IN_BATCH")
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "KeyboardInterrupt" in err and "not delivered" not in err, err
    tr = record.load(path)
    assert tr.interrupted and tr.n_ticks == 21_000  # the whole batch, not part of it
    js = _decoded(path, [record.TOPIC_JOINT_STATES])[record.TOPIC_JOINT_STATES]
    assert len(js) == 21_000


def test_unfinished_file_loads_up_to_the_last_complete_chunk(tmp_path):
    big = _tiled(_small_trace(), 10)
    path = record.write_mcap(big, tmp_path / "full.mcap")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])  # as if the process had been killed
    tr = record.load(cut)
    assert 0 < tr.n_ticks < big.n_ticks
    assert np.array_equal(tr.q, big.q[: tr.n_ticks])
    assert "truncated" in tr.error


# ----------------------------------------------------------------------------- bad inputs
def test_bad_inputs_give_clear_errors(tmp_path):
    from mcap.writer import Writer

    missing = tmp_path / "nope.mcap"
    with pytest.raises(FileNotFoundError, match="nope.mcap"):
        record.load(missing)
    junk = tmp_path / "junk.mcap"
    junk.write_text("this is not an mcap file")
    with pytest.raises(ValueError, match=r"junk.mcap.*not an MCAP"):
        record.load(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="not an MCAP"):
        record.load(empty)
    with pytest.raises(ValueError, match="is a directory, not a regular file"):
        record.load(tmp_path)
    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        s = w.register_schema("x", "jsonschema", b"{}")
        c = w.register_channel("/foo", "json", s)
        w.add_message(c, 0, b"{}", 0)
        w.finish()
    with pytest.raises(ValueError, match=r"other.mcap.*/joint_states"):
        record.load(other)


def test_bad_tick_times_are_rejected(reach, tmp_path):
    tr = Trace.__new__(Trace)
    tr.__dict__.update(reach.__dict__)
    tr.t = reach.t.copy()
    tr.t[5] = np.nan
    with pytest.raises(ValueError, match="finite"):
        record.write_mcap(tr, tmp_path / "bad.mcap")
    # the file is still finished (a valid MCAP), it just holds no ticks
    with pytest.raises(ValueError, match="no /joint_states messages"):
        record.load(tmp_path / "bad.mcap")


# ----------------------------------------------------------------------------- interop, speed
def test_rerun_reads_the_mcap(reach, tmp_path):
    from rerun.chunk import McapReader

    path = record.write_mcap(reach, tmp_path / "run.mcap")
    rows: dict[str, int] = {}
    for ch in McapReader(path, timeline_type="duration_ns").stream():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    # Rerun turns JointState into plottable scalar series and decodes our own message
    assert rows["/joint_states/position"] == reach.n_ticks
    assert rows["/joint_states/effort"] == reach.n_ticks
    assert rows["/hqp/status"] == reach.n_ticks
    assert rows["/hqp/ee_pose"] == reach.n_ticks


def _small_trace() -> Trace:
    rng = np.random.default_rng(1)
    N = 1000
    tr = Trace(joint_names=[f"joint{i}" for i in range(1, 8)], task_names=["ee", "posture"],
               capacity=N, dt=0.0005)
    tr.t[:] = np.arange(N) * tr.dt
    for k in ("q", "qd", "tau", "tau_applied", "ee_pos", "ee_target", "task_error"):
        getattr(tr, k)[:] = rng.standard_normal(getattr(tr, k).shape)
    tr.ee_quat[:] = [1.0, 0, 0, 0]
    tr.beta[:] = 1.0
    tr.solve_time[:] = rng.uniform(1e-4, 3e-4, N)
    tr.n_qp[:] = 2
    tr.manipulability[:] = 0.08
    tr.stacks = [("ee", "posture")]
    tr.events = [Event(0.1, "transition_start", "x"), Event(0.2, "transition_end", "x")]
    tr.n_ticks = N
    return tr


def _tiled(tr: Trace, reps: int) -> Trace:
    N = tr.n_ticks * reps
    big = Trace(joint_names=tr.joint_names, task_names=tr.task_names, capacity=N, dt=tr.dt)
    for k, v in tr.__dict__.items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (tr.n_ticks,):
            getattr(big, k)[:] = np.concatenate([v[: tr.n_ticks]] * reps)
    big.t[:] = np.arange(N) * tr.dt
    big.stacks, big.events, big.n_ticks = list(tr.stacks), list(tr.events), N
    return big


def test_write_and_load_speed(tmp_path):
    """10 s at 2 kHz (20,000 ticks, ~80,000 messages): generous bounds for a noisy VM."""
    big = _tiled(_small_trace(), 20)
    t0 = time.perf_counter()
    path = record.write_mcap(big, tmp_path / "big.mcap")
    t_write = time.perf_counter() - t0
    t0 = time.perf_counter()
    tr = record.load(path)
    t_load = time.perf_counter() - t0
    assert np.array_equal(tr.q, big.q)
    assert t_write < 6.0, t_write
    assert t_load < 4.0, t_load


@pytest.mark.parametrize("scenario", ["swap3", "obstacle", "singularity", "joint_limit"])
def test_ee_target_orientation_is_the_pose_it_started_at(scenario, tmp_path):
    """The EE target frame holds the orientation the EE had when its task started: the first
    /hqp/ee_target orientation equals the first /hqp/ee_pose orientation (up to sign), and
    stays constant (FrameTask holds R_ref), as decoded by mcap-ros2 from the file."""
    from hqp_bench.runs.runner import run_scenario

    res = run_scenario(scenario, out=tmp_path / "r.mcap", duration=0.05)
    msgs = _decoded(res.path)
    quat = lambda m: np.array([m.pose.orientation.w, m.pose.orientation.x,  # noqa: E731
                               m.pose.orientation.y, m.pose.orientation.z])
    poses = [quat(m) for _, _, m in msgs[record.TOPIC_EE_POSE]]
    targets = [quat(m) for _, _, m in msgs[record.TOPIC_EE_TARGET]]
    assert len(targets) == res.trace.n_ticks
    first_pose, first_target = poses[0], targets[0]
    assert abs(abs(first_pose @ first_target) - 1.0) < 1e-12
    assert not np.allclose(np.abs(first_target), [1, 0, 0, 0])  # not the identity
    np.testing.assert_array_equal(np.array(targets), np.tile(first_target, (len(targets), 1)))
