"""The signal registry (hqp_bench.signals.registry): one entry makes a recorded signal, and the
registry, the trace and the recorded channels agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hqp_bench.io import record, schema
from hqp_bench.runs import metrics
from hqp_bench.signals import registry
from hqp_bench.signals.registry import (SIGNALS, STAMP, Plot, Signal, register_signal,
                                        unregister_signal)
from hqp_bench.signals.trace import Trace
from hqp_bench.viz import blueprint as layout


@pytest.fixture
def restored_registry():
    """The registry as it was after the test, in its order."""
    saved = dict(SIGNALS)
    yield
    _restore(saved)


def _restore(saved: dict[str, Signal]) -> None:
    for name in list(SIGNALS):
        unregister_signal(name)
    for sig in saved.values():
        register_signal(sig)


def _decoded(path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema_, channel, _message, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((schema_, msg))
    return out


def _short_run() -> Trace:
    from hqp_bench.runs.demo import reach_demo

    # a 10 cm reach in 50 ms starts with a torque step that trips the Panda's torque-rate
    # reflex (and brakes the arm): the drives only saturate here
    return reach_demo(duration=0.05, move_time=0.05, reflexes=False)


def test_a_signal_of_one_entry_reaches_trace_mcap_loader_metrics_and_view(tmp_path,
                                                                       restored_registry):
    # two fields ControlOutput has and nothing records: the producer exists, one entry each
    register_signal(Signal("n_backend_qp", "", "i4", -1, "", "QPs the backend solved this "
                           "tick.", read="n_backend_qp", msg_type="uint32",
                           plot=Plot("backend_qps", "QPs solved by the backend"),
                           summary=("max_backend_qp", "max")))
    register_signal(Signal("qdd", "n", "f8", math.nan, "rad/s^2", "The solved joint "
                           "accelerations.", read="qdd"))
    tr = _short_run()
    N = tr.n_ticks
    assert tr.qdd.shape == (N, 7) and np.isfinite(tr.qdd).all()
    # written on every tick (its initial value is -1; the compiled core needs no backend)
    assert (tr.n_backend_qp >= 0).all() and (tr.n_backend_qp <= tr.n_qp).all()
    # q̈ is what the tick solved: between ticks q̇ moves by about q̈ dt (the plant's own
    # integration, friction and saturation aside)
    dqd = np.diff(tr.qd, axis=0) / tr.dt
    assert np.median(np.abs(dqd - tr.qdd[:-1])) < 0.05 * np.median(np.abs(tr.qdd))

    path = record.write_mcap(tr, tmp_path / "new_signal.mcap")
    msgs = _decoded(path)[registry.TOPIC_STATUS]
    for i in (0, N // 2, N - 1):  # decoded by mcap-ros2 from the file's own schema
        st = msgs[i][1]
        assert st.n_backend_qp == tr.n_backend_qp[i]
        assert list(st.qdd) == tr.qdd[i].tolist()
    back = record.load(path)
    assert np.array_equal(back.qdd, tr.qdd) and np.array_equal(back.n_backend_qp, tr.n_backend_qp)
    assert np.array_equal(back.q, tr.q) and np.array_equal(back.beta, tr.beta, equal_nan=True)

    m = metrics.compute(back)
    assert m.extra["max_backend_qp"] == tr.n_backend_qp.max()
    assert layout.diagnostic_views()["backend_qps"] == "QPs solved by the backend"
    assert "backend_qps" in layout.run_info("r", 0, back).signals


def test_a_recording_made_before_a_signal_existed_loads_with_its_initial_value(
        tmp_path, restored_registry):
    tr = _short_run()
    current = dict(SIGNALS)
    for name in ("deadline_missed", "manipulability", "tau_applied"):
        unregister_signal(name)
    path = record.write_mcap(tr, tmp_path / "old.mcap")
    fields = [name for _, name in schema.status_fields()]
    assert "manipulability" not in fields and "effort_applied" not in fields
    _restore(current)
    back = record.load(path)  # read by the file's own ControllerStatus schema
    assert np.isnan(back.manipulability).all() and np.isnan(back.tau_applied).all()
    assert not back.deadline_missed.any()
    assert np.array_equal(back.solve_time, tr.solve_time)
    assert np.array_equal(back.min_obstacle_distance, tr.min_obstacle_distance, equal_nan=True)
    assert np.array_equal(back.tau, tr.tau) and back.stacks == tr.stacks


def test_registry_trace_and_recorded_channels_agree(tmp_path):
    tr = _short_run()
    arrays = {k for k, v in vars(tr).items() if isinstance(v, np.ndarray) and not k.startswith("_")}
    assert arrays == set(SIGNALS)
    path = record.write_mcap(tr, tmp_path / "agree.mcap")
    decoded = _decoded(path)
    per_tick = {t for t in decoded if t != registry.TOPIC_EVENTS}
    recorded_topics = {s.topic for s in SIGNALS.values() if s.topic not in (STAMP, "")}
    assert per_tick == recorded_topics  # no channel without a signal, no signal without one
    for sig in SIGNALS.values():
        if sig.topic in (STAMP, ""):
            continue
        msg = decoded[sig.topic][0][1]
        holder = msg.pose if sig.topic in schema.POSE_TOPICS else msg
        assert hasattr(holder, sig.message_field), (sig.name, sig.topic, sig.message_field)
    # every ControllerStatus field of the file is a registered signal's (or the header's)
    status_schema = decoded[registry.TOPIC_STATUS][0][0]
    fields = {name for _, name in schema.status_fields(status_schema.data.decode())}
    mine = {s.message_field for s in registry.signals_in(registry.TOPIC_STATUS)}
    assert fields - {"stack_size"} == mine
    # and a loaded trace has every signal back
    back = record.load(path)
    for sig in SIGNALS.values():
        a, b = getattr(back, sig.name), getattr(tr, sig.name)
        if sig.topic == STAMP:  # stamps are nanoseconds
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        else:
            assert np.array_equal(a, b, equal_nan=True), sig.name


@pytest.mark.parametrize("sig, why", [
    (Signal("q", "n", "f8", 0.0, "", "x"), "registered already"),
    (Signal("x", "", "f8", 0.0, "", "x", field="n_qp"), "field 'n_qp' of /hqp/status is taken"),
    (Signal("x", "", "f8", 0.0, "", "x", topic=registry.TOPIC_JOINT_STATES),
     "has the fields position, velocity, effort only"),
    (Signal("x", "", "f8", 0.0, "", "x", topic="/elsewhere"), "is not recorded"),
    (Signal("x", "", "c16", 0.0, "", "x"), "dtype 'c16'"),
    (Signal("x", "n", "f8", 0.0, "", "x", plot=Plot("x", "x")), "only a scalar signal"),
    (Signal("x", "", "f8", 0.0, "", "x", summary=("x", "median")), "min, max or mean"),
])
def test_a_bad_entry_is_refused_with_its_reason(sig, why):
    with pytest.raises(ValueError, match=why.replace("(", r"\(")):
        register_signal(sig)
    assert sig.name == "q" or sig.name not in SIGNALS
