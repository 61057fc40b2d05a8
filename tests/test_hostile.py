"""Hostile input and faults (issue 33): every case is one line naming the file or key and exit 2
(signals: 130), never a traceback, never a hang, no corrupt file accepted, nothing recorded lost.

One section per family of the issue: model files, deep or recursive YAML, absurd numbers,
corrupt recordings, output faults, special files, messages; signals and sweep process faults
are in ``test_hostile_processes.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hqp_bench.cli.app import main
from hqp_bench.scenario.errors import ScenarioError
from hqp_bench.scenario.loading import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROOT / "models" / "panda.xml"
SWAP3 = ROOT / "scenarios" / "swap3.yaml"

BASE = textwrap.dedent("""\
    name: t
    duration: 2.0
    tasks:
      - {name: ee, type: frame, kp: 400}
      - {name: posture, type: posture, kp: 100}
    stack: [ee, posture]
    """)


def cli(*args: str, timeout: float = 60, stdin=None, **kw) -> subprocess.CompletedProcess:
    """``hqp-bench ARGS`` in a subprocess (what a user sees: stderr, exit code)."""
    kw.setdefault("stdout", subprocess.PIPE)
    return subprocess.run([sys.executable, "-m", "hqp_bench.cli", *args], stderr=subprocess.PIPE,
                          text=True, timeout=timeout, stdin=stdin, **kw)


def one_line_error(proc: subprocess.CompletedProcess, *words: str) -> str:
    """The process exited 2 with one line on stderr (no traceback) holding ``words``."""
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, err)
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)
    return err


def one_error(capsys, code: int, *words: str) -> str:
    """In-process variant of :func:`one_line_error` (``main([...])`` returned ``code``)."""
    err = capsys.readouterr().err.strip()
    assert code == 2, (code, err)
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)
    return err


# ============================================================================ 1. model files
def _model_with(tmp_path: Path, option: str) -> Path:
    text = PANDA.read_text().replace('<option timestep="0.0005"', f"<option {option}")
    assert text != PANDA.read_text()
    p = tmp_path / "arm.xml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("timestep", ["0", "-0.001", "0.01", "0.001", "0.00049"])
def test_a_model_whose_timestep_is_not_the_plants_tick_is_refused(tmp_path, timestep):
    model = _model_with(tmp_path, f'timestep="{timestep}"')
    with pytest.raises(ScenarioError, match=r"timestep .* 2 kHz") as e:
        parse_scenario(BASE + f"model: {model}\n", tmp_path / "s.yaml")
    assert e.value.key == "model" and e.value.line == 7


def test_a_model_without_a_timestep_is_mujocos_2_ms_and_refused(tmp_path):
    model = _model_with(tmp_path, 'timestep="0.0005"'.replace('timestep="0.0005"', ""))
    with pytest.raises(ScenarioError, match="timestep 0.002 s"):
        parse_scenario(BASE + f"model: {model}\n", tmp_path / "s.yaml")


def test_the_plant_refuses_a_timestep_that_cannot_run():
    import mujoco

    from hqp_bench.model.plant import MujocoPlant

    for ts in (0.0, -0.001):
        m = mujoco.MjModel.from_xml_path(str(PANDA))
        m.opt.timestep = ts
        with pytest.raises(ValueError, match="timestep must be > 0"):
            MujocoPlant(m)


def test_the_cli_reports_a_zero_timestep_in_one_line(tmp_path):
    model = _model_with(tmp_path, 'timestep="0"')
    sc = tmp_path / "s.yaml"
    sc.write_text(BASE + f"model: {model}\n")
    for cmd in ("validate", "run"):
        one_line_error(cli(cmd, str(sc), *(["--out", str(tmp_path)] if cmd == "run" else [])),
                       "s.yaml:7", "model", "timestep 0 s")


# ============================================================================ 2. deep / recursive YAML
def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize("doc", [
    "scenario: " + _nested(900),                       # a deep list where a sweep file looks
    BASE + "events: " + _nested(900),                  # deep in a scenario
    BASE + "plant: " + "{a: " * 500 + "1" + "}" * 500,  # deep mappings
    "- " * 300 + "x",                                   # block sequences
])
def test_deep_yaml_is_one_error_from_validate_and_sweep(tmp_path, doc):
    p = tmp_path / "deep.yaml"
    p.write_text(doc + "\n")
    for cmd in (["validate", str(p)], ["sweep", str(p), "--quiet", "--out", str(tmp_path / "o")]):
        one_line_error(cli(*cmd), "deep.yaml", "nested deeper than 64")


def test_nesting_to_the_limit_is_still_read():
    from hqp_bench.scenario.yaml_lines import MAX_DEPTH, load_yaml_value

    v = load_yaml_value(_nested(MAX_DEPTH))
    for _ in range(MAX_DEPTH - 1):
        (v,) = v
    assert v == []
    with pytest.raises(ScenarioError, match="nested deeper"):
        load_yaml_value(_nested(MAX_DEPTH + 1))


BOMB = "[" + ",".join(
    ["&a [1,2,3,4,5,6,7,8,9]"]
    + [f"&{b} [" + ",".join([f"*{a}"] * 9) + "]" for a, b in zip("abcdefgh", "bcdefghi")]) + "]"


@pytest.mark.parametrize("value, words", [
    ("&a [*a]", "recursive YAML alias"),
    ("&a {x: *a}", "recursive YAML alias"),
    (BOMB, "more than 200000 nodes"),
    (_nested(300), "nested deeper than 64"),
])
def test_set_values_have_the_files_guards(value, words):
    assert len(BOMB) < 400
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError, match=re.escape(words)) as e:
        load_scenario(SWAP3, [f"tasks.T2.kp={value}"])
    assert time.perf_counter() - t0 < 10
    assert e.value.override == f"tasks.T2.kp={value}" and e.value.key == "tasks.T2.kp"


def test_grid_values_have_the_files_guards(tmp_path):
    for value, words in (("&a [*a]", "recursive YAML alias"), (BOMB, "200000 nodes")):
        one_line_error(cli("sweep", "swap3", "--grid", f"tasks.T2.kp={value}", "--quiet",
                           "--out", str(tmp_path / "o"), timeout=30), "--grid", words)


# ============================================================================ 8. special files
@pytest.mark.parametrize("kind", ["fifo", "dir", "devnull", "devzero"])
def test_special_files_as_the_scenario(tmp_path, kind):
    if kind == "fifo":
        p = tmp_path / "s.yaml"
        os.mkfifo(p)
        what = "a FIFO"
    elif kind == "dir":
        p = tmp_path / "s.yaml"
        p.mkdir()
        what = "a directory"
    else:
        p = Path("/dev/null" if kind == "devnull" else "/dev/zero")
        what = "a character device"
    for cmd in ("validate", "run", "sweep"):
        extra = ["--out", str(tmp_path / "o")] if cmd != "validate" else []
        one_line_error(cli(cmd, str(p), *extra, timeout=30), str(p), what)


@pytest.mark.parametrize("kind", ["devnull", "dir", "fifo", "devzero"])
def test_special_files_as_the_model(tmp_path, kind):
    if kind == "dir":
        model, what = tmp_path, "a directory"
    elif kind == "fifo":
        model, what = tmp_path / "m.xml", "a FIFO"
        os.mkfifo(model)
    else:
        model, what = Path(f"/dev/{kind[3:]}"), "a character device"
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as e:
        parse_scenario(BASE + f"model: {model}\n", tmp_path / "s.yaml")
    assert time.perf_counter() - t0 < 10
    assert e.value.key == "model" and what in e.value.reason
    assert "does not exist" not in e.value.reason


def test_a_huge_scenario_file_is_refused_without_reading_it_all(tmp_path):
    p = tmp_path / "big.yaml"
    with open(p, "wb") as f:
        f.truncate(64 << 20)  # sparse: 64 MiB of zeros
    with pytest.raises(ScenarioError, match="larger than 4 MiB"):
        load_scenario(p)


@pytest.mark.parametrize("kind", ["fifo", "dir", "devnull", "devzero"])
def test_special_files_as_a_recording(tmp_path, kind, capsys):
    if kind == "fifo":
        p = tmp_path / "r.mcap"
        os.mkfifo(p)
    elif kind == "dir":
        p = tmp_path / "r.mcap"
        p.mkdir()
    else:
        p = Path(f"/dev/{kind[3:]}")
    for cmd in (["report", str(p)], ["compare", str(p), str(p)]):
        proc = cli(*cmd, timeout=30)
        one_line_error(proc, str(p), "not a regular file")


# ============================================================================ 3. absurd numbers
@pytest.mark.parametrize("override, key, words", [
    ("tasks.T2.kp=1e308", "tasks[1].kp", "must be <= 1e+06"),
    ("tasks.T2.kp=1e20", "tasks[1].kp", "kp·dt²"),
    ("tasks.T2.kp=[1, 2, 3, 4, 5, 6, 2e6]", "tasks[1].kp", "[6] must be <= 1e+06"),
    ("tasks.T2.kd=1e100", "tasks[1].kd", "must be <= 2000"),
    ("avoidance.joint_limits.kp=1e9", "avoidance.joint_limits.kp", "must be <= 1e+06"),
    ("avoidance.joint_limits.kv=1e9", "avoidance.joint_limits.kv", "must be <= 2000"),
    ("plant.noise_std=1e300", "plant.noise_std", "must be <= 0.1"),
    ("duration=0.0002", "duration", "must be >= 0.0005"),
    ("duration=1e-300", "duration", "must be >= 0.0005"),
    ("plant.pushes=[{t: 0, duration: 1, body: link3, force: [0, 0, -1e300]}]",
     "plant.pushes[0].force", "within ±10000"),
    ("tasks.T2.kp=1" + "0" * 400, "tasks[1].kp", "too large for a number"),
])
def test_numbers_that_cannot_run_are_refused_with_the_reason(override, key, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario(SWAP3, [override])
    assert e.value.key == key and words in e.value.reason, str(e.value)
    assert e.value.override == override


def test_the_bounds_themselves_are_accepted():
    sc = load_scenario(SWAP3, ["tasks.T2.kp=1e6", "tasks.T2.kd=2000", "plant.noise_std=0.1",
                               "duration=0.0005"])
    assert sc.task("T2").kp == 1e6 and sc.duration == 0.0005


def test_a_one_tick_run_reports_without_a_traceback(tmp_path):
    proc = cli("run", "joint_limit", "--quiet", "--set", "duration=0.0005", "--out", str(tmp_path))
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "1 ticks" in proc.stdout
    rep = cli("report", str(tmp_path / "joint_limit.mcap"))
    assert rep.returncode == 0 and "joint_limit" in rep.stdout, rep.stderr


def test_metrics_of_a_trace_without_ticks():
    from hqp_bench.runs import metrics
    from hqp_bench.signals.trace import Trace

    tr = Trace(joint_names=["a", "b"], task_names=["x"], capacity=4, dt=0.5e-3)
    tr.meta["soft_limits"] = {"q_min": [-1, -1], "q_max": [1, 1]}
    m = metrics.compute(tr)
    assert m.ticks == 0 and m.max_joint_excursion_deg == [0.0, 0.0]


# ============================================================================ 4. corrupt recordings
@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real 3 s recording (several 1 MiB zstd chunks)."""
    out = tmp_path_factory.mktemp("rec")
    proc = cli("run", "joint_limit", "--quiet", "--set", "duration=3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out / "joint_limit.mcap"


def _chunk_data_span(path: Path, k: int = 0) -> tuple[int, int]:
    """(offset, length) of the compressed records of the file's ``k``-th chunk."""
    import struct

    from mcap.reader import make_reader

    with open(path, "rb") as f:
        ci = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)[k]
    data = path.read_bytes()
    pos = ci.chunk_start_offset + 9 + 8 + 8 + 8 + 4
    (n,) = struct.unpack_from("<I", data, pos)
    pos += 4 + n
    (length,) = struct.unpack_from("<Q", data, pos)
    return pos + 8, length


@pytest.mark.parametrize("where", [0.5, 0.1, 0.9])
def test_a_flipped_byte_in_a_chunk_is_refused_by_every_reader(recording, tmp_path, where):
    from hqp_bench.io.record import load

    off, length = _chunk_data_span(recording)
    data = bytearray(recording.read_bytes())
    data[off + int(length * where)] ^= 0x40
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"bad.mcap: the chunk at byte \d+ (fails its CRC|does "
                       r"not decompress|decompresses to)"):
        load(bad)
    one_line_error(cli("report", str(bad)), "bad.mcap", "chunk")
    one_line_error(cli("view", str(bad), "--save", str(tmp_path / "v.rrd")), "bad.mcap", "chunk")
    one_line_error(cli("golden", "--from", str(bad), "--out", str(tmp_path)), "bad.mcap", "chunk")
    assert not (tmp_path / "bad.npz").exists() and not (tmp_path / "v.rrd").exists()


@pytest.mark.parametrize("chunk, share", [(0, 0.8), (0, 0.5), (1, 0.3), (-1, 0.5), (None, 0.5)])
def test_a_cut_recording_loads_what_is_there_and_says_so(recording, tmp_path, chunk, share):
    """Cut inside a chunk's compressed data (the first: only what its complete zstd blocks
    hold), or at half the file."""
    import numpy as np

    from hqp_bench.io.record import load

    whole = load(recording)
    data = recording.read_bytes()
    if chunk is None:
        end = int(len(data) * share)
    else:
        off, length = _chunk_data_span(recording, chunk)
        end = off + int(length * share)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:end])
    tr = load(cut)
    assert 0 < tr.n_ticks < whole.n_ticks
    assert np.array_equal(tr.q[: tr.n_ticks], whole.q[: tr.n_ticks])
    assert np.array_equal(tr.tau[: tr.n_ticks], whole.tau[: tr.n_ticks])
    assert "truncated" in tr.error
    rep = cli("report", str(cut))
    assert rep.returncode == 0 and "cut [truncated]" in rep.stdout, rep.stdout + rep.stderr


def test_a_recording_cut_before_its_first_tick_says_truncated(recording, tmp_path):
    cut = tmp_path / "stub.mcap"
    cut.write_bytes(recording.read_bytes()[:200])
    err = one_line_error(cli("report", str(cut)), "stub.mcap", "truncated")
    assert "not an hqp_bench recording" not in err


# ============================================================================ 5. output faults
def test_two_runs_with_the_same_out_leave_one_whole_recording(tmp_path):
    from hqp_bench.io.record import load

    out = tmp_path / "same.mcap"
    cmd = [sys.executable, "-m", "hqp_bench.cli", "run", "joint_limit", "--quiet", "--set",
           "duration=1.0", "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    tr = load(out)
    assert tr.n_ticks == 2000 and not tr.error
    assert sorted(x.name for x in tmp_path.iterdir()) == ["same.mcap"]  # no temporary left


def test_outputs_are_checked_before_the_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    t0 = time.perf_counter()
    one_line_error(cli("experiments", "--out", str(blocker / "logs")), "logs",
                   "is a file, not a folder")
    one_line_error(cli("run", "joint_limit", "--out", str(blocker / "x.mcap")), "file")
    one_line_error(cli("bench", "--json", str(blocker / "b.json"), "--duration", "0.1"),
                   "b.json")
    one_line_error(cli("bench", "--json", str(tmp_path / "nope" / "b.json")), "b.json",
                   "--json file cannot be written", "does not exist")
    assert not (tmp_path / "nope").exists()  # a check makes no folder for a --json file
    one_line_error(cli("bench", "--json", str(tmp_path)), "the --json file is a folder")
    assert time.perf_counter() - t0 < 60  # each answered at once (a bench takes minutes)
    assert not list(blocker.parent.glob("*.mcap*"))


def test_a_full_output_device_is_one_line(recording):
    with open("/dev/full", "w") as full:
        proc = cli("report", str(recording), "--json", stdout=full)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == "hqp-bench report: cannot write the output: No space left on device"


@pytest.mark.parametrize("args", [["report", "{rec}"], ["report", "{rec}", "--json"],
                                  ["compare", "{rec}", "{rec}"], ["golden", "--list"],
                                  ["list"]])
def test_a_closed_pipe_ends_quietly(recording, args):
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line (| head -0)
    try:
        proc = cli(*[a.format(rec=recording) for a in args], stdout=w)
    finally:
        os.close(w)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


@pytest.fixture
def small_disk(tmp_path):
    """A 300 kB tmpfs (root only; skipped where mounting is not allowed)."""
    import shutil

    d = tmp_path / "small"
    d.mkdir()
    mount = shutil.which("mount")
    if mount is None or os.geteuid() != 0 or subprocess.run(
            [mount, "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(d)],
            capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    yield d
    subprocess.run(["umount", str(d)], capture_output=True)


def test_a_full_disk_mid_run_is_one_line_and_keeps_the_recording(small_disk):
    from hqp_bench.io.record import load

    out = small_disk / "big.mcap"
    proc = cli("run", "swap3", "--quiet", "--set", "duration=4", "--out", str(out), timeout=180)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "No space left on device" in proc.stderr and "big.mcap" in proc.stderr
    assert [p.name for p in small_disk.iterdir()] == ["big.mcap"]  # under its name, no temporary
    tr = load(out)
    assert tr.n_ticks > 0 and "truncated" in tr.error
    rep = cli("report", str(out))
    assert rep.returncode == 0 and "big [truncated]" in rep.stdout


# ============================================================================ 9. messages
def test_a_set_key_not_in_the_file_is_blamed_on_the_set():
    o = "avoidance.joint_limits.soft_limits_deg.joint1=[-1,1]"
    with pytest.raises(ScenarioError) as e:
        load_scenario(SWAP3, [o])
    assert e.value.override == o and e.value.line is None
    assert not str(e.value).startswith(f"{SWAP3}:1")


def test_a_huge_integer_is_too_large_not_not_a_number(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(BASE.replace("duration: 2.0", "duration: 1" + "0" * 400))
    with pytest.raises(ScenarioError, match="too large for a number") as e:
        load_scenario(p)
    assert e.value.line == 2 and "must be a number" not in e.value.reason


@pytest.mark.parametrize("channels", ["", ",", " , "])
def test_compare_with_no_channel_is_an_error(recording, channels):
    one_line_error(cli("compare", str(recording), str(recording), "--channels", channels),
                   "no channel")


@pytest.mark.parametrize("args", [["--decimation", "0"], ["--decimation", "-3"], ["--jobs", "0"]])
def test_golden_counts_must_be_positive(recording, tmp_path, args):
    one_line_error(cli("golden", "--from", str(recording), "--out", str(tmp_path), *args),
                   "must be >= 1")
    assert not list(tmp_path.glob("*.npz"))


def test_a_sweep_file_of_a_sweep_file_says_so(tmp_path):
    inner = tmp_path / "inner.yaml"
    inner.write_text("scenario: swap3\ngrid:\n  tasks.T2.kp: [50, 60]\n")
    outer = tmp_path / "outer.yaml"
    outer.write_text("scenario: inner.yaml\n")
    for cmd in ("validate", "sweep"):
        one_line_error(cli(cmd, str(outer)), "outer.yaml:1", "itself a sweep file")


def test_a_campaign_too_large_is_refused_at_once(tmp_path):
    t0 = time.perf_counter()
    one_line_error(cli("sweep", "swap3", "--seeds", "100000000", "--out", str(tmp_path)),
                   "100000000 variants", "at most 20000")
    assert time.perf_counter() - t0 < 30


def test_the_report_table_flags_partial_runs():
    from hqp_bench.runs.metrics import compute
    from hqp_bench.runs.report import metrics_table
    from hqp_bench.signals.trace import Trace

    rows = {}
    for label, interrupted, error in (("whole", False, ""), ("cut", False, "file is truncated"),
                                      ("stopped", True, ""), ("broke", False, "ValueError: x")):
        tr = Trace(joint_names=["a"], task_names=["x"], capacity=2, dt=0.5e-3)
        tr.n_ticks = 2
        tr.interrupted, tr.error = interrupted, error
        rows[label] = compute(tr)
    table = metrics_table(rows)
    assert "| whole |" in table and "| cut [truncated] |" in table
    assert "| stopped [interrupted] |" in table and "| broke [failed] |" in table


def _import_failing(interrupted: bool):
    """A stand-in for the parser's imports: an extension module whose initialisation fails,
    interrupted by Ctrl-C (mujoco and numpy report that as "ImportError: initialization
    failed" with the KeyboardInterrupt as its context) or for another reason."""
    def build_parser():
        try:
            if interrupted:
                raise KeyboardInterrupt
            raise RuntimeError("a broken build")
        except BaseException:
            raise ImportError("initialization failed")
    return build_parser


def test_ctrl_c_inside_an_extension_import_is_an_interrupt(monkeypatch, capsys):
    """The race behind test_ctrl_c_during_start_up_is_no_traceback, made deterministic: an
    ImportError caused by a KeyboardInterrupt is an interrupt (exit 130, one line); any other
    ImportError is not swallowed."""
    from hqp_bench.cli import app

    monkeypatch.setattr(app, "build_parser", _import_failing(True))
    assert app.main(["validate", "swap3"]) == 130
    assert capsys.readouterr().err == "hqp-bench: interrupted\n"
    monkeypatch.setattr(app, "build_parser", _import_failing(False))
    with pytest.raises(ImportError, match="initialization failed"):
        app.main(["validate", "swap3"])
