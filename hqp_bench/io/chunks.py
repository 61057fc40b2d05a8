"""Reading the records of an MCAP file, chunk by chunk: every chunk checked against its CRC,
an unfinished file (no summary) read front to back up to its last complete record. The
messages come out grouped by channel (:class:`Raw`); :mod:`hqp_bench.io.loader` decodes them."""

from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAGIC", "Raw", "Corrupt", "check_file", "read_raw", "topic_messages", "schema_name"]

MAGIC = b"\x89MCAP0\r\n"


def check_file(path: Path) -> None:
    from hqp_bench.io.files import check_input_file

    check_input_file(path, "recording")  # a FIFO would block the read, /dev/zero never end
    with open(path, "rb") as f:
        head = f.read(8)
    if head != MAGIC:
        raise ValueError(f"{path}: not an MCAP file (bad magic bytes {head[:8]!r})")


class Raw:
    """Messages of one file grouped by topic: data (list of bytes) and log times."""

    def __init__(self) -> None:
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.by_channel: dict[int, tuple[list, list]] = {}
        self.truncated = ""

    def add_chunk_records(self, data: bytes) -> None:
        """Walk the records of a decompressed chunk (messages fast, schemas/channels via mcap)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema

        unpack = struct.unpack_from
        pos, end = 0, len(data)
        by = self.by_channel
        while pos + 9 <= end:
            op, length = unpack("<BQ", data, pos)
            body = pos + 9
            if body + length > end:  # the last record of a chunk cut off (a truncated file)
                break
            if op == 0x05:  # message
                cid, _seq, log_time = unpack("<HIQ", data, body)
                lst = by.get(cid)
                if lst is None:
                    lst = by[cid] = ([], [])
                lst[0].append(data[body + 22:body + length])
                lst[1].append(log_time)
            elif op == 0x03:
                s = Schema.read(ReadDataStream(io.BytesIO(data[body:body + length])))
                self.schemas[s.id] = s
            elif op == 0x04:
                c = Channel.read(ReadDataStream(io.BytesIO(data[body:body + length])))
                self.channels[c.id] = c
            pos = body + length


class Corrupt(ValueError):
    """A recording whose bytes are not what was written (a chunk's CRC, a record's length)."""


def chunk_data(compression: str, data: bytes, size: int, crc: int, where: str,
                partial: bool = False) -> bytes:
    """A chunk's records, decompressed; checked against the chunk's CRC of them (``crc`` 0:
    none was written). ``partial``: the chunk was cut off (a truncated file), so decompress
    what there is (zstd: up to its last complete block) and check nothing."""
    import zlib

    try:
        if compression == "zstd":
            import zstandard

            if partial:
                out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
            else:
                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            if partial:
                return b""
            import lz4.frame

            out = lz4.frame.decompress(data)
        elif compression == "":
            out = data
        else:
            raise Corrupt(f"{where} has an unknown compression {compression[:20]!r}")
    except Corrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd / lz4 errors of damaged data
        if partial:
            return b""
        raise Corrupt(f"{where} does not decompress ({type(exc).__name__}: "
                       f"{(str(exc).splitlines() or [''])[0]})") from None
    if not partial:
        if len(out) != size:
            raise Corrupt(f"{where} decompresses to {len(out)} bytes, not the {size} it says")
        if crc and zlib.crc32(out) != crc:
            raise Corrupt(f"{where} fails its CRC check (stored {crc:#010x}, computed "
                           f"{zlib.crc32(out):#010x}): the file is corrupt")
    return out


def parse_chunk(body: bytes, where: str, partial: bool = False) -> bytes:
    """The records of a Chunk record's ``body`` (MCAP: start, end time, uncompressed size and
    CRC, compression, records), CRC-checked unless ``partial``."""
    if len(body) < 32:
        return b""
    size, crc = struct.unpack_from("<QI", body, 16)
    (n,) = struct.unpack_from("<I", body, 28)
    pos = 32 + n
    if pos + 8 > len(body):
        return b""
    compression = body[32:pos].decode("utf-8", "replace")
    (rec_len,) = struct.unpack_from("<Q", body, pos)
    data = body[pos + 8:pos + 8 + rec_len]
    if not partial and len(data) != rec_len:
        raise Corrupt(f"{where} is shorter than its length says")
    return chunk_data(compression, data, size, crc, where, partial=partial or len(data) < rec_len)


def read_raw(path: Path) -> Raw:
    """The messages, channels, schemas and metadata of a recording. Every chunk is checked
    against its CRC (a damaged chunk is a :class:`Corrupt` ValueError, never garbage loaded
    as data). A file without a summary (unfinished: killed, cut off, a full disk) is read front
    to back, a chunk cut off in the middle up to its last complete record, and
    ``raw.truncated`` says where it ends."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Channel, Chunk, Metadata, Schema

    raw = Raw()
    size = path.stat().st_size
    with open(path, "rb") as f:
        summary = None
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
        except Exception:  # noqa: BLE001 - no footer/summary: fall back to a linear scan
            summary = None
        if summary is not None and summary.chunk_indexes:
            raw.schemas.update(summary.schemas)
            raw.channels.update(summary.channels)
            for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                where = f"{path}: the chunk at byte {ci.chunk_start_offset}"
                if ci.chunk_start_offset + ci.chunk_length > size:
                    raise Corrupt(f"{where} ends past the end of the file")
                f.seek(ci.chunk_start_offset)
                head = f.read(9)
                if len(head) < 9 or head[0] != 0x06 or \
                        struct.unpack_from("<Q", head, 1)[0] != ci.chunk_length - 9:
                    raise Corrupt(f"{where} is not where the file's index says it is")
                try:
                    chunk = Chunk.read(ReadDataStream(f))
                except Exception as exc:  # noqa: BLE001
                    raise Corrupt(f"{where} cannot be read ({type(exc).__name__})") from None
                raw.add_chunk_records(chunk_data(chunk.compression, chunk.data,
                                                  chunk.uncompressed_size, chunk.uncompressed_crc,
                                                  where))
            try:
                for m in reader.iter_metadata():
                    raw.metadata[m.name] = dict(m.metadata)
            except Exception as exc:  # noqa: BLE001 - a damaged metadata record or index
                raise Corrupt(f"{path}: the metadata cannot be read ({type(exc).__name__}): "
                               "the file is corrupt") from None
            return raw
        # No summary (an unfinished file): scan front to back, keep what is complete.
        if summary is not None:  # (a finished file without chunks: no tick was written)
            raw.schemas.update(summary.schemas)
            raw.channels.update(summary.channels)
        pos = 8
        try:
            f.seek(pos)
            while True:
                head = f.read(9)
                if len(head) < 9:
                    if head or pos < size:
                        raw.truncated = f"file is truncated at byte {size} (a record header cut off)"
                    else:
                        raw.truncated = "file ends without its summary (not finished)"
                    break
                op, length = struct.unpack("<BQ", head)
                body = f.read(min(length, size - pos - 9))
                cut = len(body) < length
                where = f"{path}: the chunk at byte {pos}"
                if op == 0x06:  # chunk
                    raw.add_chunk_records(parse_chunk(body, where, partial=cut))
                elif cut:
                    pass
                elif op == 0x03:
                    sc = Schema.read(ReadDataStream(io.BytesIO(body)))
                    raw.schemas[sc.id] = sc
                elif op == 0x04:
                    c = Channel.read(ReadDataStream(io.BytesIO(body)))
                    raw.channels[c.id] = c
                elif op == 0x0C:
                    m = Metadata.read(ReadDataStream(io.BytesIO(body)))
                    raw.metadata[m.name] = dict(m.metadata)
                elif op == 0x05 and len(body) >= 22:  # a message outside chunks
                    cid, _seq, log_time = struct.unpack_from("<HIQ", body, 0)
                    lst = raw.by_channel.setdefault(cid, ([], []))
                    lst[0].append(body[22:])
                    lst[1].append(log_time)
                elif op in (0x0F, 0x02):  # data end, footer: the end of the data
                    if summary is None:  # there is a footer, but its summary did not read
                        raw.truncated = ("file has no readable summary (not finished, or damaged "
                                         "after its data)")
                    break
                if cut:
                    raw.truncated = (f"file is truncated at byte {size} of a record of "
                                     f"{9 + length} bytes at byte {pos}; loaded what was complete")
                    break
                pos += 9 + length
        except Corrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a record whose bytes do not parse
            raise Corrupt(f"{path}: the record at byte {pos} cannot be read "
                           f"({type(exc).__name__}): the file is corrupt") from None
    return raw


def topic_messages(raw: Raw, topic: str) -> tuple[list[bytes], np.ndarray]:
    datas: list[bytes] = []
    times: list[int] = []
    for cid, ch in raw.channels.items():
        if ch.topic == topic and cid in raw.by_channel:
            d, t = raw.by_channel[cid]
            datas.extend(d)
            times.extend(t)
    t_arr = np.asarray(times, dtype=np.int64)
    if len(t_arr) and np.any(np.diff(t_arr) < 0):
        order = np.argsort(t_arr, kind="stable")
        datas = [datas[i] for i in order.tolist()]
        t_arr = t_arr[order]
    return datas, t_arr


def schema_name(raw: Raw, topic: str) -> str | None:
    for ch in raw.channels.values():
        if ch.topic == topic:
            s = raw.schemas.get(ch.schema_id)
            return s.name if s is not None else None
    return None
