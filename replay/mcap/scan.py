"""A fast, defensive MCAP scanner: every message of the wanted channels as numpy arrays.

It lists the file's top-level records once (a few per chunk), then, in file order,
decompresses each chunk, checks its CRC and finds the messages through the chunk's message
indexes, checked against the records themselves, so no per-message Python runs on the usual
file. Records the indexes do not cover (schemas and channels inside chunks, unindexed
messages) are walked one by one, and so is a chunk without indexes. A sink can take each
chunk's messages of a topic while the chunk is fresh in memory (``read_joint_log`` decodes
them there). A file cut off mid-recording is read up to its last complete chunk;
:attr:`ScanResult.truncated` says so.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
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


Sink = Callable[[ChannelInfo, MessageBlock, int], None]


@dataclass
class ScanResult:
    path: Path
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    blocks: dict[int, list[MessageBlock]] = field(default_factory=dict)  # of channels without a sink
    counts: dict[int, int] = field(default_factory=dict)  # messages collected per channel
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    profile: str = ""
    library: str = ""
    chunks: int = 0
    truncated: bool = False
    recovered_bytes: int = 0
    file_bytes: int = 0

    def count(self, channel_id: int) -> int:
        return self.counts.get(channel_id, 0)

    def channels_on(self, topic: str) -> list[ChannelInfo]:
        return [c for c in self.channels.values() if c.topic == topic]

    def topics(self) -> dict[str, tuple[str, int]]:
        """topic -> (schema name, message count)."""
        out: dict[str, tuple[str, int]] = {}
        for c in self.channels.values():
            prev = out.get(c.topic, (c.schema_name, 0))
            out[c.topic] = (prev[0], prev[1] + self.count(c.id))
        return out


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


class _Scanner:
    def __init__(self, path: Path, wanted_topics: set[str] | None, sinks: dict[str, Sink] | None = None):
        self.r = ScanResult(path)
        self.wanted = wanted_topics  # None: all
        self.sinks = sinks or {}
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.expected: dict[int, int] = {}  # messages per channel, as the message indexes count them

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
        return c is not None and (self.wanted is None or c.topic in self.wanted)

    def add(self, cid: int, buf: np.ndarray, rec_start: np.ndarray, rec_len: np.ndarray, log_time: np.ndarray):
        block = MessageBlock(buf, rec_start + _MSG_HEAD, rec_len - 22, log_time)
        self.r.counts[cid] = self.r.counts.get(cid, 0) + len(rec_start)
        channel = self.r.channels[cid]
        sink = self.sinks.get(channel.topic)
        if sink is None:
            self.r.blocks.setdefault(cid, []).append(block)
        else:
            sink(channel, block, self.expected.get(cid, 0))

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
            if self.want(cid):
                a = np.array(rows, dtype=np.int64).reshape(-1, 3)
                self.add(cid, buf, a[:, 0], a[:, 1], a[:, 2])

    def inflate(self, body, at: int) -> bytes:
        """A chunk's records, decompressed and checked against its length and CRC."""
        start_t, end_t, usize, crc = struct.unpack_from("<QQQI", body, 0)
        compression, pos = _string(body, 28)
        n = _u64.unpack_from(body, pos)[0]
        data = body[pos + 8:pos + 8 + n]
        if pos + 8 + n > len(body):
            raise CorruptLogError(f"chunk at byte {at} is shorter than it says", self.r.path)
        try:
            if compression == "zstd":
                raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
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
        return raw

    def chunk(self, raw: bytes, indexes: list) -> None:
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
            if not len(off):
                per_channel.append((cid, off, off, off))
                continue
            if off.min() < 0 or off.max() + _MSG_HEAD > len(raw):
                return False
            head = _heads(buf, off)
            length = head["length"].astype(np.int64)
            if (np.any(head["opcode"] != Opcode.MESSAGE) or np.any(head["channel"] != cid)
                    or np.any(length < 22) or np.any(off + 9 + length > len(raw))):
                return False
            per_channel.append((cid, off, length, head["log_time"].astype(np.int64)))
            starts.append(off)
            ends.append(off + 9 + length)
        s = np.concatenate(starts) if starts else np.zeros(0, np.int64)
        e = np.concatenate(ends) if ends else np.zeros(0, np.int64)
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
            if self.want(cid):
                self.add(cid, buf, off, length, log_time)
        return True

    def count_indexed(self, indexes: list) -> None:
        """Add a chunk's message counts per channel, as its indexes claim them, to ``expected`` (a hint only:
        never more entries than an index record holds)."""
        for body in indexes:
            if len(body) >= 6:
                cid, nbytes = _u16.unpack_from(body, 0)[0], _u32.unpack_from(body, 2)[0]
                if 6 + nbytes <= len(body):
                    self.expected[cid] = self.expected.get(cid, 0) + nbytes // 16

    # -- the file -----------------------------------------------------------------------------
    def records(self, data: bytes) -> list[tuple]:
        """The top-level records that matter, in file order: (opcode, byte offset, body, message indexes).

        Stops at the data end or footer (``truncated`` stays False), at a record running past the end
        of the file (a cut-off recording), or at an invalid opcode (kept, to be reported in its place).
        """
        r = self.r
        view = memoryview(data)
        pos, n = len(MAGIC), len(data)
        out: list[tuple] = []
        indexes: list | None = None  # the message indexes of the chunk just before, while they follow it
        r.truncated = True
        while pos < n:
            if n - pos < 9:
                break
            op, length = data[pos], _u64.unpack_from(data, pos + 1)[0]
            if pos + 9 + length > n:
                break
            body = view[pos + 9:pos + 9 + length]
            pos += 9 + length
            if op == Opcode.MESSAGE_INDEX and indexes is not None:
                indexes.append(body)
                continue
            indexes = None
            if op == Opcode.CHUNK:
                indexes = []
                out.append((op, pos - 9 - length, body, indexes))
            elif op in _KEPT:
                out.append((op, pos - 9 - length, body, None))
            elif op in (Opcode.DATA_END, Opcode.FOOTER):
                r.truncated = False
                break
            elif op == 0:  # the spec reserves 0x00 as invalid: a damaged file
                out.append((op, pos - 9 - length, body, None))
                break
            # Anything else (attachments, indexes, statistics, the spec's user records 0x80-0xFF
            # and opcodes of later versions) is skipped, as the mcap library's reader does.
        r.recovered_bytes = pos
        return out

    def scan(self, data: bytes) -> ScanResult:
        r = self.r
        r.file_bytes = len(data)
        if not data:
            raise LogError("empty file", r.path)
        if not data.startswith(MAGIC):
            raise NotMcapError("not an MCAP file (no MCAP magic bytes at the start)", r.path)
        records = self.records(data)
        for op, _, _, indexes in records:
            if op == Opcode.CHUNK:
                self.count_indexed(indexes)
        for op, at, body, indexes in records:
            if op == Opcode.CHUNK:
                self.chunk(self.inflate(body, at), indexes)
            elif op == Opcode.SCHEMA:
                self.schema(body)
            elif op == Opcode.CHANNEL:
                self.channel(body)
            elif op == Opcode.MESSAGE:
                self.walk(data, np.frombuffer(data, np.uint8), at, at + 9 + len(body))
            elif op == Opcode.METADATA:
                name, p = _string(body, 0)
                r.metadata[name], _ = _string_map(body, p)
            elif op == Opcode.HEADER:
                r.profile, p = _string(body, 0)
                r.library, _ = _string(body, p)
            else:
                raise CorruptLogError(f"invalid record opcode 0x00 at byte {at}", r.path)
        return r


_KEPT = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.METADATA, Opcode.HEADER)
_HEAD = np.dtype({"names": ["opcode", "length", "channel", "log_time"], "formats": ["u1", "<u8", "<u2", "<u8"],
                  "offsets": [0, 1, 9, 15], "itemsize": _MSG_HEAD})


def _heads(buf: np.ndarray, off: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of the message record headers at byte offsets ``off`` (each in ``buf``).

    A view of a header at every byte offset, gathered field by field: about 3x faster than
    gathering the bytes and reinterpreting them.
    """
    every = np.ndarray((len(buf) - _MSG_HEAD + 1,), _HEAD, buffer=buf, strides=(1,))
    return {f: every[f][off] for f in _HEAD.names}


def scan_mcap(path: str | Path, topics: set[str] | None = None, sinks: dict[str, Sink] | None = None) -> ScanResult:
    """Scan one MCAP file; ``topics`` limits which channels' messages are collected.

    ``sinks`` maps a topic to a function that takes each block of its messages as soon as its chunk
    is read, while the chunk is fresh in memory, with the channel's message count from the indexes
    (0 without them): those blocks are not kept in :attr:`ScanResult.blocks`, only counted.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise LogError("is a folder, not an MCAP file", path) from None
    except OSError as err:
        raise LogError(f"cannot read ({err.strerror or err})", path) from None
    try:
        return _Scanner(path, topics, sinks).scan(data)
    except LogError:
        raise
    except (struct.error, ValueError, IndexError, UnicodeDecodeError, OverflowError, MemoryError) as err:
        raise CorruptLogError(f"cannot parse the file ({type(err).__name__}: {err})", path) from None
