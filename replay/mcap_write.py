"""Write ros2-profile MCAP files in bulk: message records, indexes and chunks built with numpy.

The ``mcap`` library's ``Writer.add_message`` costs a Python call per message; a simulated
log is a few fixed-size streams sampled together, so each chunk is one structured array
(one row per sample holding every stream's message record) and its message index another.
Everything else (header, schemas, channels, metadata, statistics, summary, footer) is
written with the ``mcap`` library's own record classes.
"""

from __future__ import annotations

import os
import struct
import tempfile
import zlib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC

CHUNK_BYTES = 1 << 20  # uncompressed chunk size, as the mcap library's default
_MESSAGE_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time


@dataclass
class Stream:
    """One topic sampled on the shared time base: payloads are [N, size] uint8."""

    topic: str
    schema_name: str
    schema_text: str
    payloads: np.ndarray


@dataclass
class Event:
    """A message at one time, off the shared time base (ground-truth changes)."""

    topic: str
    schema_name: str
    schema_text: str
    log_time_ns: int
    payload: bytes


def _record_dtype(size: int) -> np.dtype:
    return np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                     ("log_time", "<u8"), ("publish_time", "<u8"), ("data", "u1", (size,))])


def _message_index(channel: int, times: np.ndarray, offsets: np.ndarray) -> bytes:
    head = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + 16 * len(times), channel, 16 * len(times))
    pairs = np.empty((len(times), 2), "<u8")
    pairs[:, 0], pairs[:, 1] = times, offsets
    return head + pairs.tobytes()


def _single_record(channel: int, sequence: int, log_time: int, data: bytes) -> bytes:
    return struct.pack("<BQHIQQ", Opcode.MESSAGE, _MESSAGE_HEADER + len(data), channel, sequence,
                       log_time, log_time) + data


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; rename it into place only if the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_output(path: str | Path, mode: str = "wb"):
    """Yield a file open beside ``path``; rename it into place only if the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, mode) as f:
        yield f


def write_mcap(path: str | Path, time_ns: np.ndarray, streams: list[Stream], events: list[Event] = (),
               metadata: dict[str, dict[str, str]] | None = None, library: str = "",
               chunk_bytes: int = CHUNK_BYTES) -> None:
    """Write one ros2 MCAP file atomically: zstd chunks, message and chunk indexes, CRCs."""
    time_ns = np.asarray(time_ns, np.int64)
    n = len(time_ns)
    schemas: dict[str, Schema] = {}
    channels: dict[str, Channel] = {}
    for item in [*streams, *events]:
        if item.schema_name not in schemas:
            schemas[item.schema_name] = Schema(id=len(schemas) + 1, name=item.schema_name, encoding="ros2msg",
                                               data=item.schema_text.encode())
        if item.topic not in channels:
            channels[item.topic] = Channel(id=len(channels) + 1, topic=item.topic, message_encoding="cdr",
                                           schema_id=schemas[item.schema_name].id, metadata={})

    row_dtype = np.dtype([(f"s{i}", _record_dtype(s.payloads.shape[1])) for i, s in enumerate(streams)])
    rows = np.empty(n, row_dtype)
    for i, s in enumerate(streams):
        rec = rows[f"s{i}"]
        rec["opcode"] = Opcode.MESSAGE
        rec["length"] = _MESSAGE_HEADER + s.payloads.shape[1]
        rec["channel"] = channels[s.topic].id
        rec["sequence"] = np.arange(n, dtype=np.uint32)
        rec["log_time"] = time_ns
        rec["publish_time"] = time_ns
        rec["data"] = s.payloads
    stream_offsets = [row_dtype.fields[f"s{i}"][1] for i in range(len(streams))]

    # Chunk boundaries: every ``per_chunk`` samples, and at each event so it sits in time order.
    per_chunk = max(1, chunk_bytes // max(1, row_dtype.itemsize))
    events = sorted(events, key=lambda e: e.log_time_ns)
    event_at = np.searchsorted(time_ns, [e.log_time_ns for e in events]) if events else np.array([], int)
    bounds = sorted({0, n, *range(0, n, per_chunk), *event_at.tolist()})
    if bounds[-1] != n:
        bounds.append(n)

    out = RecordBuilder()
    compressor = zstandard.ZstdCompressor()
    counts = {c.id: 0 for c in channels.values()}
    chunk_indexes: list[ChunkIndex] = []
    metadata_indexes: list[MetadataIndex] = []
    event_sequence: dict[str, int] = {}

    with atomic_output(path) as f:
        f.write(MCAP0_MAGIC)
        Header(profile="ros2", library=library or LIBRARY_IDENTIFIER).write(out)
        for schema in schemas.values():
            schema.write(out)
        for channel in channels.values():
            channel.write(out)
        for name, values in (metadata or {}).items():
            offset = len(MCAP0_MAGIC) + out.count
            Metadata(name=name, metadata=dict(values)).write(out)
            metadata_indexes.append(MetadataIndex(offset=offset, length=len(MCAP0_MAGIC) + out.count - offset, name=name))
        f.write(out.end())

        k = 0  # next event
        for j0, j1 in zip(bounds[:-1], bounds[1:]):
            prefix = bytearray()
            ev_times: dict[int, list[tuple[int, int]]] = {}
            while k < len(events) and (event_at[k] == j0 or (j1 == n and event_at[k] >= n)):
                e = events[k]
                cid = channels[e.topic].id
                seq = event_sequence.get(e.topic, 0)
                event_sequence[e.topic] = seq + 1
                ev_times.setdefault(cid, []).append((e.log_time_ns, len(prefix)))
                prefix += _single_record(cid, seq, e.log_time_ns, e.payload)
                counts[cid] += 1
                k += 1
            if j1 == j0 and not prefix:
                continue
            data = bytes(prefix) + rows[j0:j1].tobytes()
            t_chunk = [*time_ns[j0:j1].tolist()[:1], *time_ns[j0:j1].tolist()[-1:],
                       *(t for v in ev_times.values() for t, _ in v)]
            compressed = compressor.compress(data)
            chunk_start = f.tell()
            Chunk(compression="zstd", data=compressed, message_start_time=min(t_chunk),
                  message_end_time=max(t_chunk), uncompressed_crc=zlib.crc32(data),
                  uncompressed_size=len(data)).write(out)
            f.write(out.end())
            index_start = f.tell()
            index_offsets: dict[int, int] = {}
            index_bytes = bytearray()
            row_base = len(prefix) + np.arange(j1 - j0, dtype=np.int64) * row_dtype.itemsize
            for cid, pairs in ev_times.items():
                index_offsets[cid] = index_start + len(index_bytes)
                t, o = np.array(pairs).T
                index_bytes += _message_index(cid, t, o)
            for s, base in zip(streams, stream_offsets):
                cid = channels[s.topic].id
                if j1 > j0:
                    index_offsets[cid] = index_start + len(index_bytes)
                    index_bytes += _message_index(cid, time_ns[j0:j1], row_base + base)
                    counts[cid] += j1 - j0
            f.write(index_bytes)
            chunk_indexes.append(ChunkIndex(
                message_start_time=min(t_chunk), message_end_time=max(t_chunk), chunk_start_offset=chunk_start,
                chunk_length=index_start - chunk_start, message_index_offsets=index_offsets,
                message_index_length=len(index_bytes), compression="zstd",
                compressed_size=len(compressed), uncompressed_size=len(data)))

        DataEnd(data_section_crc=0).write(out)
        f.write(out.end())

        summary_start = f.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records) -> None:
            start = summary.count
            for record in records:
                record.write(summary)
            if summary.count > start:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start, group_length=summary.count - start))

        all_times = [int(time_ns[0]), int(time_ns[-1])] if n else []
        all_times += [e.log_time_ns for e in events]
        group(Opcode.SCHEMA, schemas.values())
        group(Opcode.CHANNEL, channels.values())
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(channels), channel_message_counts=counts,
            chunk_count=len(chunk_indexes), message_count=sum(counts.values()),
            message_end_time=max(all_times, default=0), message_start_time=min(all_times, default=0),
            metadata_count=len(metadata_indexes), schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, chunk_indexes)
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_data = summary.end()
        crc = zlib.crc32(summary_data)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        f.write(summary_data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(out)
        f.write(out.end())
        f.write(MCAP0_MAGIC)
