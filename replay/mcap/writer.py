"""Write ros2-profile MCAP files in bulk: message records, indexes and chunks built with numpy.

The ``mcap`` library's ``Writer.add_message`` costs a Python call per message; a simulated
log is a few fixed-size streams sampled together, so each chunk is one structured array
(one row per sample holding every stream's message record) and its message index another.
Everything else (header, schemas, channels, metadata, statistics, summary, footer) is
written with the ``mcap`` library's own record classes.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC

from ..files import atomic_output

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


def _registry(items) -> tuple[dict[str, Schema], dict[str, Channel]]:
    """One schema per message type and one channel per topic, numbered in order of appearance."""
    schemas: dict[str, Schema] = {}
    channels: dict[str, Channel] = {}
    for item in items:
        if item.schema_name not in schemas:
            schemas[item.schema_name] = Schema(id=len(schemas) + 1, name=item.schema_name, encoding="ros2msg",
                                               data=item.schema_text.encode())
        if item.topic not in channels:
            channels[item.topic] = Channel(id=len(channels) + 1, topic=item.topic, message_encoding="cdr",
                                           schema_id=schemas[item.schema_name].id, metadata={})
    return schemas, channels


def _sample_records(time_ns: np.ndarray, streams: list[Stream], channels: dict[str, Channel]) -> np.ndarray:
    """One row per sample holding the message record of every stream, ready to be written as bytes."""
    n = len(time_ns)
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
    return rows


def _chunk_bounds(time_ns: np.ndarray, event_at: np.ndarray, per_chunk: int) -> list[int]:
    """Sample indices where chunks start: every ``per_chunk`` samples, and at each event (time order)."""
    n = len(time_ns)
    bounds = sorted({0, n, *range(0, n, per_chunk), *event_at.tolist()})
    if bounds[-1] != n:
        bounds.append(n)
    return bounds


class _ChunkWriter:
    """Writes the data section: chunks of sample rows with the events due before them, and their indexes."""

    def __init__(self, f, time_ns, rows, streams, channels, events, event_at):
        self.f, self.time_ns, self.rows, self.events, self.event_at = f, time_ns, rows, events, event_at
        self.stream_channels = [channels[s.topic].id for s in streams]
        self.stream_offsets = [rows.dtype.fields[f"s{i}"][1] for i in range(len(streams))]
        self.channels = channels
        self.counts = {c.id: 0 for c in channels.values()}
        self.chunk_indexes: list[ChunkIndex] = []
        self.compressor = zstandard.ZstdCompressor()
        self.next_event = 0
        self.event_sequence: dict[str, int] = {}
        self.out = RecordBuilder()

    def _event_records(self, j0: int, last: bool) -> tuple[bytearray, dict[int, list[tuple[int, int]]]]:
        """The events that open the chunk starting at sample ``j0`` (all the rest for the last one)."""
        prefix = bytearray()
        ev_times: dict[int, list[tuple[int, int]]] = {}
        k = self.next_event
        while k < len(self.events) and (self.event_at[k] == j0 or (last and self.event_at[k] >= len(self.time_ns))):
            e = self.events[k]
            cid = self.channels[e.topic].id
            seq = self.event_sequence.get(e.topic, 0)
            self.event_sequence[e.topic] = seq + 1
            ev_times.setdefault(cid, []).append((e.log_time_ns, len(prefix)))
            prefix += _single_record(cid, seq, e.log_time_ns, e.payload)
            self.counts[cid] += 1
            k += 1
        self.next_event = k
        return prefix, ev_times

    def chunk(self, j0: int, j1: int) -> None:
        f, n, time_ns = self.f, len(self.time_ns), self.time_ns
        prefix, ev_times = self._event_records(j0, j1 == n)
        if j1 == j0 and not prefix:
            return
        data = bytes(prefix) + self.rows[j0:j1].tobytes()
        t_chunk = [*time_ns[j0:j1].tolist()[:1], *time_ns[j0:j1].tolist()[-1:],
                   *(t for v in ev_times.values() for t, _ in v)]
        compressed = self.compressor.compress(data)
        chunk_start = f.tell()
        Chunk(compression="zstd", data=compressed, message_start_time=min(t_chunk),
              message_end_time=max(t_chunk), uncompressed_crc=zlib.crc32(data),
              uncompressed_size=len(data)).write(self.out)
        f.write(self.out.end())
        index_start = f.tell()
        index_offsets: dict[int, int] = {}
        index_bytes = bytearray()
        row_base = len(prefix) + np.arange(j1 - j0, dtype=np.int64) * self.rows.dtype.itemsize
        for cid, pairs in ev_times.items():
            index_offsets[cid] = index_start + len(index_bytes)
            t, o = np.array(pairs).T
            index_bytes += _message_index(cid, t, o)
        for cid, base in zip(self.stream_channels, self.stream_offsets):
            if j1 > j0:
                index_offsets[cid] = index_start + len(index_bytes)
                index_bytes += _message_index(cid, time_ns[j0:j1], row_base + base)
                self.counts[cid] += j1 - j0
        f.write(index_bytes)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=min(t_chunk), message_end_time=max(t_chunk), chunk_start_offset=chunk_start,
            chunk_length=index_start - chunk_start, message_index_offsets=index_offsets,
            message_index_length=len(index_bytes), compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))


def _write_summary(f, schemas, channels, counts, chunk_indexes, metadata_indexes, times: list[int]) -> None:
    """Summary section (schemas, channels, statistics, chunk and metadata indexes, offsets) and footer."""
    summary_start = f.tell()
    summary = RecordBuilder()
    offsets: list[SummaryOffset] = []

    def group(opcode: Opcode, records) -> None:
        start = summary.count
        for record in records:
            record.write(summary)
        if summary.count > start:
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=summary.count - start))

    group(Opcode.SCHEMA, schemas.values())
    group(Opcode.CHANNEL, channels.values())
    group(Opcode.STATISTICS, [Statistics(
        attachment_count=0, channel_count=len(channels), channel_message_counts=counts,
        chunk_count=len(chunk_indexes), message_count=sum(counts.values()),
        message_end_time=max(times, default=0), message_start_time=min(times, default=0),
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
    out = RecordBuilder()
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(out)
    f.write(out.end())
    f.write(MCAP0_MAGIC)


def write_mcap(path: str | Path, time_ns: np.ndarray, streams: list[Stream], events: list[Event] = (),
               metadata: dict[str, dict[str, str]] | None = None, library: str = "",
               chunk_bytes: int = CHUNK_BYTES) -> None:
    """Write one ros2 MCAP file atomically: zstd chunks, message and chunk indexes, CRCs."""
    time_ns = np.asarray(time_ns, np.int64)
    schemas, channels = _registry([*streams, *events])
    rows = _sample_records(time_ns, streams, channels)
    events = sorted(events, key=lambda e: e.log_time_ns)
    event_at = np.searchsorted(time_ns, [e.log_time_ns for e in events]) if events else np.array([], int)
    bounds = _chunk_bounds(time_ns, event_at, max(1, chunk_bytes // max(1, rows.dtype.itemsize)))

    with atomic_output(path) as f:
        f.write(MCAP0_MAGIC)
        head = RecordBuilder()
        Header(profile="ros2", library=library or LIBRARY_IDENTIFIER).write(head)
        for schema in schemas.values():
            schema.write(head)
        for channel in channels.values():
            channel.write(head)
        metadata_indexes: list[MetadataIndex] = []
        for name, values in (metadata or {}).items():
            offset = len(MCAP0_MAGIC) + head.count
            Metadata(name=name, metadata=dict(values)).write(head)
            metadata_indexes.append(MetadataIndex(offset=offset, length=len(MCAP0_MAGIC) + head.count - offset,
                                                  name=name))
        f.write(head.end())

        chunks = _ChunkWriter(f, time_ns, rows, streams, channels, events, event_at)
        for j0, j1 in zip(bounds[:-1], bounds[1:]):
            chunks.chunk(j0, j1)
        end = RecordBuilder()
        DataEnd(data_section_crc=0).write(end)
        f.write(end.end())

        times = ([int(time_ns[0]), int(time_ns[-1])] if len(time_ns) else []) + [e.log_time_ns for e in events]
        _write_summary(f, schemas, channels, chunks.counts, chunks.chunk_indexes, metadata_indexes, times)
