"""A fast, defensive MCAP scanner: every message of the wanted channels as numpy arrays.

It walks the file's top-level records once (a few per chunk), decompresses each chunk and
checks its CRC, then finds the messages through the chunk's message indexes, checked against
the records themselves, so no per-message Python runs on the usual file. Records the indexes
do not cover (schemas and channels inside chunks, unindexed messages) are walked one by one,
and so is a chunk without indexes. A file cut off mid-recording is read up to its last
complete chunk; :attr:`ScanResult.truncated` says so.

Every message record is counted, on every channel, wanted or not (``ScanResult.counts``): the
true count of what the file holds. The file's own summary (the Statistics record's
``channel_message_counts``) is kept beside it (``ScanResult.summary_counts``) to check against.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zstandard
from mcap.opcode import Opcode

from ..errors import CorruptLogError, LogError, NotMcapError

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log time, publish time
_u16, _u32, _u64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


@dataclass
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_text: str


@dataclass
class MessageBlock:
    """Messages of one channel inside one buffer: payload ``i`` is ``buf[start[i]:start[i] + size[i]]``."""

    buf: np.ndarray  # uint8
    start: np.ndarray  # int64 payload offsets
    size: np.ndarray  # int64 payload lengths
    log_time: np.ndarray  # int64

    def payload(self, i: int) -> bytes:
        return self.buf[self.start[i]:self.start[i] + self.size[i]].tobytes()


@dataclass
class ScanResult:
    path: Path
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    blocks: dict[int, list[MessageBlock]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    profile: str = ""
    library: str = ""
    counts: dict[int, int] = field(default_factory=dict)  # channel id -> message records in the file
    summary_counts: dict[int, int] | None = None  # what the file's Statistics record says, when it has one
    chunks: int = 0
    truncated: bool = False
    recovered_bytes: int = 0
    file_bytes: int = 0

    def count(self, channel_id: int) -> int:
        """Message records of the channel in the file (collected or not)."""
        return self.counts.get(channel_id, 0)

    def channels_on(self, topic: str) -> list[ChannelInfo]:
        return [c for c in self.channels.values() if c.topic == topic]

    def topics(self) -> dict[str, tuple[str, int]]:
        """topic -> (schema name, message count), for every topic of the file."""
        out: dict[str, tuple[str, int]] = {}
        for c in self.channels.values():
            prev = out.get(c.topic, (c.schema_name, 0))
            out[c.topic] = (prev[0], prev[1] + self.count(c.id))
        return out

    def summary_mismatches(self) -> list[str]:
        """Topics whose count in the file's own summary differs from the records it holds."""
        if self.summary_counts is None or self.truncated:
            return []
        return [f"{c.topic}: the file's summary says {self.summary_counts.get(c.id, 0):,} messages, "
                f"its records hold {self.count(c.id):,}" for c in self.channels.values()
                if self.summary_counts.get(c.id, 0) != self.count(c.id)]


def _string(body, pos: int) -> tuple[str, int]:
    n = _u32.unpack_from(body, pos)[0]
    return bytes(body[pos + 4:pos + 4 + n]).decode("utf-8"), pos + 4 + n


def _string_map(body, pos: int) -> tuple[dict[str, str], int]:
    total = _u32.unpack_from(body, pos)[0]
    pos += 4
    end, out = pos + total, {}
    while pos < end:
        k, pos = _string(body, pos)
        v, pos = _string(body, pos)
        out[k] = v
    return out, pos


Wanted = set[str] | Callable[[ChannelInfo], bool] | None  # topics, a test of the channel, or None: all


class _Scanner:
    def __init__(self, path: Path, wanted: Wanted):
        self.r = ScanResult(path)
        self.wanted = wanted
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.zstd = zstandard.ZstdDecompressor()  # one context for every chunk

    # -- records that matter wherever they are --------------------------------------------
    def schema(self, body) -> None:
        sid = _u16.unpack_from(body, 0)[0]
        name, pos = _string(body, 2)
        encoding, pos = _string(body, pos)
        n = _u32.unpack_from(body, pos)[0]
        self.schemas[sid] = (name, encoding, bytes(body[pos + 4:pos + 4 + n]).decode("utf-8", "replace"))

    def channel(self, body) -> None:
        cid, sid = _u16.unpack_from(body, 0)[0], _u16.unpack_from(body, 2)[0]
        topic, pos = _string(body, 4)
        encoding, pos = _string(body, pos)
        name, s_enc, text = self.schemas.get(sid, ("", "", ""))
        self.r.channels[cid] = ChannelInfo(cid, topic, encoding, name, s_enc, text)

    def want(self, cid: int) -> bool:
        c = self.r.channels.get(cid)
        if c is None or self.wanted is None:
            return c is not None
        return self.wanted(c) if callable(self.wanted) else c.topic in self.wanted

    def counted(self, cid: int, n: int) -> None:
        self.r.counts[cid] = self.r.counts.get(cid, 0) + n

    def statistics(self, body) -> None:
        """The Statistics record's channel_message_counts (a map of u16 channel id -> u64 count)."""
        pos = 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8  # message, schema, channel, attachment, metadata, chunk counts; times
        n = _u32.unpack_from(body, pos)[0]
        pairs = np.frombuffer(bytes(body[pos + 4:pos + 4 + n]), np.dtype([("id", "<u2"), ("n", "<u8")]))
        self.r.summary_counts = {int(c): int(k) for c, k in zip(pairs["id"], pairs["n"])}

    def add(self, cid: int, buf: np.ndarray, rec_start: np.ndarray, rec_len: np.ndarray, log_time: np.ndarray):
        self.r.blocks.setdefault(cid, []).append(MessageBlock(buf, rec_start + _MSG_HEAD, rec_len - 22, log_time))

    # -- chunks -----------------------------------------------------------------------------
    def walk(self, raw, buf: np.ndarray, begin: int, end: int) -> None:
        """Records in ``raw[begin:end]`` one at a time (the slow path)."""
        found: dict[int, list[tuple[int, int, int]]] = {}
        pos = begin
        while pos < end:
            if end - pos < 9:
                raise CorruptLogError("a chunk ends inside a record header", self.r.path)
            op, length = raw[pos], _u64.unpack_from(raw, pos + 1)[0]
            if pos + 9 + length > end:
                raise CorruptLogError("a record runs past the end of its chunk", self.r.path)
            body = raw[pos + 9:pos + 9 + length]
            if op == Opcode.MESSAGE:
                if length < 22:
                    raise CorruptLogError("a message record is too short", self.r.path)
                cid = _u16.unpack_from(body, 0)[0]
                found.setdefault(cid, []).append((pos, length, _u64.unpack_from(body, 6)[0]))
            elif op == Opcode.SCHEMA:
                self.schema(body)
            elif op == Opcode.CHANNEL:
                self.channel(body)
            pos += 9 + length
        for cid, rows in found.items():
            self.counted(cid, len(rows))
            if self.want(cid):
                a = np.array(rows, dtype=np.int64).reshape(-1, 3)
                self.add(cid, buf, a[:, 0], a[:, 1], a[:, 2])

    def chunk(self, body, at: int, indexes: list) -> None:
        start_t, end_t, usize, crc = struct.unpack_from("<QQQI", body, 0)
        compression, pos = _string(body, 28)
        n = _u64.unpack_from(body, pos)[0]
        data = body[pos + 8:pos + 8 + n]
        if pos + 8 + n > len(body):
            raise CorruptLogError(f"chunk at byte {at} is shorter than it says", self.r.path)
        try:
            if compression == "zstd":
                raw = self.zstd.decompress(data, max_output_size=usize)
            elif compression == "lz4":
                import lz4.frame  # optional: only lz4-compressed files need it

                raw = lz4.frame.decompress(bytes(data))
            elif compression == "":
                raw = bytes(data)
            else:
                raise CorruptLogError(f"chunk at byte {at} uses unknown compression {compression!r}", self.r.path)
        except zstandard.ZstdError as err:
            raise CorruptLogError(f"chunk at byte {at} does not decompress ({err})", self.r.path) from None
        if len(raw) != usize:
            raise CorruptLogError(f"chunk at byte {at} decompresses to {len(raw)} bytes, not {usize}", self.r.path)
        if crc and zlib.crc32(raw) != crc:
            raise CorruptLogError(f"chunk at byte {at} fails its CRC check", self.r.path)
        self.r.chunks += 1
        buf = np.frombuffer(raw, np.uint8)
        if not self.indexed(raw, buf, indexes):
            self.walk(raw, buf, 0, len(raw))

    def indexed(self, raw: bytes, buf: np.ndarray, indexes: list) -> bool:
        """Use the chunk's message indexes; False (walk instead) when they do not match the records."""
        if not indexes:
            return False
        per_channel, starts, ends = [], [], []
        for body in indexes:
            cid, nbytes = _u16.unpack_from(body, 0)[0], _u32.unpack_from(body, 2)[0]
            if nbytes % 16 or 6 + nbytes > len(body):
                return False
            pairs = np.frombuffer(body, "<u8", count=nbytes // 8, offset=6).reshape(-1, 2).astype(np.int64)
            off = pairs[:, 1]
            if len(off) and (off.min() < 0 or off.max() + _MSG_HEAD > len(raw)):
                return False
            head = _heads(buf, off)
            length = head["length"].astype(np.int64)
            if (np.any(head["opcode"] != Opcode.MESSAGE) or np.any(head["channel"] != cid)
                    or np.any(length < 22) or np.any(off + 9 + length > len(raw))):
                return False
            log_time = head["log_time"].astype(np.int64)
            per_channel.append((cid, off, length, log_time))
            starts.append(off)
            ends.append(off + 9 + length)
        s, e = np.concatenate(starts), np.concatenate(ends)
        order = np.argsort(s, kind="stable")
        s, e = s[order], e[order]
        if np.any(s[1:] < e[:-1]):  # overlapping records: the index is wrong
            return False
        # Walk what the indexes leave out: schemas and channels, unindexed messages.
        gap_from = np.concatenate([[0], e])
        gap_to = np.concatenate([s, [len(raw)]])
        for a, b in zip(gap_from[gap_from < gap_to], gap_to[gap_from < gap_to]):
            self.walk(raw, buf, int(a), int(b))
        for cid, off, length, log_time in per_channel:
            self.counted(cid, len(off))
            if self.want(cid):
                self.add(cid, buf, off, length, log_time)
        return True

    # -- the file -----------------------------------------------------------------------------
    def scan(self, data: bytes) -> ScanResult:
        r = self.r
        r.file_bytes = len(data)
        if not data:
            raise LogError("empty file", r.path)
        if not data.startswith(MAGIC):
            raise NotMcapError("not an MCAP file (no MCAP magic bytes at the start)", r.path)
        view = memoryview(data)
        pos, n = len(MAGIC), len(data)
        pending_chunk: tuple | None = None
        finished = False
        while pos < n:
            if n - pos < 9:
                break
            op, length = data[pos], _u64.unpack_from(data, pos + 1)[0]
            if pos + 9 + length > n:
                break
            body = view[pos + 9:pos + 9 + length]
            if op == Opcode.MESSAGE_INDEX and pending_chunk is not None:
                pending_chunk[2].append(body)
                pos += 9 + length
                continue
            if pending_chunk is not None:
                self.chunk(*pending_chunk)
                pending_chunk = None
            if op == Opcode.CHUNK:
                pending_chunk = (body, pos, [])
            elif op == Opcode.SCHEMA:
                self.schema(body)
            elif op == Opcode.CHANNEL:
                self.channel(body)
            elif op == Opcode.MESSAGE:
                self.walk(data, np.frombuffer(data, np.uint8), pos, pos + 9 + length)
            elif op == Opcode.METADATA:
                name, p = _string(body, 0)
                r.metadata[name], _ = _string_map(body, p)
            elif op == Opcode.HEADER:
                r.profile, p = _string(body, 0)
                r.library, _ = _string(body, p)
            elif op == Opcode.FOOTER:
                finished = True
                pos += 9 + length
                break
            elif op == Opcode.DATA_END:  # the summary section follows: only its Statistics matter
                finished = True
                self.summary(data, view, pos + 9 + length)
                pos += 9 + length
                break
            elif op == 0:  # the spec reserves 0x00 as invalid: a damaged file
                raise CorruptLogError(f"invalid record opcode 0x00 at byte {pos}", r.path)
            # Anything else (attachments, indexes, statistics, the spec's user records 0x80-0xFF
            # and opcodes of later versions) is skipped, as the mcap library's reader does.
            pos += 9 + length
        if pending_chunk is not None:
            self.chunk(*pending_chunk)
        r.truncated = not finished
        r.recovered_bytes = pos
        return r


    def summary(self, data: bytes, view: memoryview, pos: int) -> None:
        """Read the Statistics record of the summary section, if the file has one (it may not)."""
        n = len(data)
        while n - pos >= 9:
            op, length = data[pos], _u64.unpack_from(data, pos + 1)[0]
            if pos + 9 + length > n or op == Opcode.FOOTER:
                return
            if op == Opcode.STATISTICS:
                try:
                    self.statistics(view[pos + 9:pos + 9 + length])
                except (struct.error, ValueError):  # a damaged summary only loses the cross-check
                    self.r.summary_counts = None
                return
            pos += 9 + length


_HEAD = np.dtype({"names": ["opcode", "length", "channel", "log_time"], "formats": ["u1", "<u8", "<u2", "<u8"],
                  "offsets": [0, 1, 9, 15], "itemsize": _MSG_HEAD})


def _heads(buf: np.ndarray, off: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of the message record headers at byte offsets ``off`` (each in ``buf``).

    A view of a header at every byte offset, gathered field by field: about 3x faster than
    gathering the bytes and reinterpreting them.
    """
    if not len(off):
        return {f: np.zeros(0, _HEAD[f]) for f in _HEAD.names}
    every = np.ndarray((len(buf) - _MSG_HEAD + 1,), _HEAD, buffer=buf, strides=(1,))
    return {f: every[f][off] for f in _HEAD.names}


def scan_mcap(path: str | Path, topics: Wanted = None) -> ScanResult:
    """Scan one MCAP file; ``topics`` (names, or a test of a :class:`ChannelInfo`) limits which
    channels' messages are collected. Every channel's messages are counted."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise LogError("is a folder, not an MCAP file", path) from None
    except OSError as err:
        raise LogError(f"cannot read ({err.strerror or err})", path) from None
    try:
        return _Scanner(path, topics).scan(data)
    except LogError:
        raise
    except (struct.error, ValueError, IndexError, UnicodeDecodeError, OverflowError, MemoryError) as err:
        raise CorruptLogError(f"cannot parse the file ({type(err).__name__}: {err})", path) from None
