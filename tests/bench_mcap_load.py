"""Benchmark, not a test (run ``.venv/bin/python tests/bench_mcap_load.py``; see
docs/recording.md). Loads a 60,000-tick recording two ways in one run: ``record.load`` as it is
(mcap's reader for the summary, the chunk index and decompression; message records walked by
opcode) and ``record.load`` with the message loop replaced by mcap's ``iter_messages()``."""
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "io"))
from test_record import _small_trace, _tiled
from hqp_bench.io import chunks, loader, record

def read_raw_library(path):
    from mcap.reader import make_reader
    raw = chunks.Raw()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        raw.schemas.update(summary.schemas)
        raw.channels.update(summary.channels)
        by = raw.by_channel
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            lst = by.get(channel.id)
            if lst is None:
                lst = by[channel.id] = ([], [])
            lst[0].append(message.data)
            lst[1].append(message.log_time)
        for m in reader.iter_metadata():
            raw.metadata[m.name] = dict(m.metadata)
    return raw

big = _tiled(_small_trace(), 60)
d = Path(tempfile.mkdtemp())
path = record.write_mcap(big, d / "big.mcap")
n_msgs = sum(len(d) for d, _ in chunks.read_raw(path).by_channel.values())
print(f"{big.n_ticks} ticks, {n_msgs} messages, {path.stat().st_size/1e6:.1f} MB")
hand = loader.read_raw
ref = record.load(path)
times = {"opcode walk": [], "iter_messages": []}
for rep in range(3):
    for name, fn in (("opcode walk", hand), ("iter_messages", read_raw_library)):
        loader.read_raw = fn
        t0 = time.perf_counter()
        tr = record.load(path)
        times[name].append(time.perf_counter() - t0)
        assert np.array_equal(tr.q, ref.q) and tr.n_ticks == ref.n_ticks
loader.read_raw = hand
for k, v in times.items():
    print(f"{k:14s} min {min(v):.3f} s  (all: {', '.join(f'{x:.3f}' for x in v)})")
print(f"ratio iter_messages / opcode walk: {min(times['iter_messages'])/min(times['opcode walk']):.2f}")
