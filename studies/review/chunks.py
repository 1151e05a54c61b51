"""A fast scan of a finished MCAP file's chunks: message times and where each message lies, per topic.

The `mcap` reader builds a record object per message (~62k msg/s here); a review opens an hour of
recording, ~10^6 messages, so this walks the decompressed chunks with `struct` instead and decodes only
what it is asked for. Messages are located by (chunk number, offset in the decompressed chunk), so a
seek decompresses one chunk (a small LRU keeps the chunks around the current time).
"""

from __future__ import annotations

import os
import struct
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard
from mcap.reader import make_reader

from studies.recording.errors import RecordingError
from studies.recording.salvage import unreadable_message

_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_RECORD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_U16 = struct.Struct("<H")
_OP_MESSAGE_INDEX = 0x07
_HEAD = _RECORD.size + _MESSAGE.size  # a message record's bytes before its data
CHUNK_CACHE = 4  # decompressed chunks kept (a seek and its neighbours)


@dataclass
class TopicRefs:
    """Where every message of one topic lies: log times [ns], chunk numbers, record offsets in the chunk."""

    times: list[np.ndarray] = field(default_factory=list)  # one array per chunk
    chunks: list[np.ndarray] = field(default_factory=list)
    offsets: list[np.ndarray] = field(default_factory=list)

    def add(self, chunk: int, times, offsets) -> None:
        times = np.asarray(times, dtype=np.int64)
        self.times.append(times)
        self.chunks.append(np.full(len(times), chunk, dtype=np.int32))
        self.offsets.append(np.asarray(offsets, dtype=np.int64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times, chunks, offsets), sorted by time (stable: file order breaks ties)."""
        if not self.times:
            return np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int64)
        times, chunks, offsets = np.concatenate(self.times), np.concatenate(self.chunks), np.concatenate(self.offsets)
        order = np.argsort(times, kind="stable")
        return times[order], chunks[order], offsets[order]


class ChunkFile:
    """A finished MCAP opened for scanning and random access to its messages by location."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._file = open(self.path, "rb")  # noqa: SIM115 - kept open for seeks
        try:
            summary = make_reader(self._file).get_summary()
        except Exception as exc:  # the mcap reader raises several types for a torn or foreign file
            self._file.close()
            raise RecordingError(unreadable_message(self.path, exc)) from exc
        if summary is None or not summary.chunk_indexes:
            self._file.close()
            raise RecordingError(unreadable_message(self.path, "no summary or chunk index"))
        self.summary = summary
        self.chunk_indexes = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        self.topic_of = {cid: c.topic for cid, c in summary.channels.items()}
        self._cache: OrderedDict[int, bytes] = OrderedDict()
        self._zstd = zstandard.ZstdDecompressor()

    def close(self) -> None:
        self._file.close()

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """Every MCAP Metadata record, by name."""
        self._file.seek(0)
        return {m.name: dict(m.metadata) for m in make_reader(self._file).iter_metadata()}

    def chunk(self, k: int) -> bytes:
        """The decompressed records of chunk k (cached)."""
        data = self._cache.get(k)
        if data is not None:
            self._cache.move_to_end(k)
            return data
        index = self.chunk_indexes[k]
        self._file.seek(index.chunk_start_offset)
        raw = self._file.read(index.chunk_length)
        opcode, _ = _RECORD.unpack_from(raw, 0)
        if opcode != _OP_CHUNK:
            raise RecordingError(f"{self.path}: no chunk record at offset {index.chunk_start_offset}")
        i = _RECORD.size + _CHUNK_HEAD.size
        size = _CHUNK_HEAD.unpack_from(raw, _RECORD.size)[2]
        (n,) = _U32.unpack_from(raw, i)
        compression = raw[i + 4 : i + 4 + n].decode()
        i += 4 + n
        (length,) = _U64.unpack_from(raw, i)
        body = raw[i + 8 : i + 8 + length]
        if compression == "zstd":
            data = self._zstd.decompress(body, max_output_size=size)
        elif compression == "":
            data = bytes(body)
        else:
            raise RecordingError(f"{self.path}: unsupported chunk compression {compression!r}")
        self._cache[k] = data
        if len(self._cache) > CHUNK_CACHE:
            self._cache.popitem(last=False)
        return data

    def message(self, chunk: int, offset: int) -> bytes:
        """The data of the message record at `offset` of chunk `chunk`."""
        data = self.chunk(chunk)
        _, length = _RECORD.unpack_from(data, offset)
        return data[offset + _HEAD : offset + _RECORD.size + length]

    def _message_index(self, k: int) -> dict[int, tuple[np.ndarray, np.ndarray]] | None:
        """{channel id: (log times, record offsets)} from chunk k's MessageIndex records, None if it has none."""
        index = self.chunk_indexes[k]
        if not index.message_index_offsets or not index.message_index_length:
            return None
        self._file.seek(index.chunk_start_offset + index.chunk_length)
        raw = self._file.read(index.message_index_length)
        out, i = {}, 0
        while i < len(raw):
            opcode, length = _RECORD.unpack_from(raw, i)
            if opcode == _OP_MESSAGE_INDEX:
                (cid,) = _U16.unpack_from(raw, i + _RECORD.size)
                (size,) = _U32.unpack_from(raw, i + _RECORD.size + 2)
                start = i + _RECORD.size + 6
                pairs = np.frombuffer(raw, dtype="<u8", count=size // 8, offset=start).reshape(-1, 2)
                out[cid] = (pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64))
            i += _RECORD.size + length
        return out

    def _walk(self, k: int) -> dict[int, tuple[list[int], list[int]]]:
        """{channel id: (log times, record offsets)} by walking chunk k's records (no message index)."""
        data, out = self.chunk(k), {}
        i, n = 0, len(data)
        while i < n:
            opcode, length = _RECORD.unpack_from(data, i)
            if opcode == _OP_MESSAGE:
                cid, _, log_time, _ = _MESSAGE.unpack_from(data, i + _RECORD.size)
                times, offsets = out.setdefault(cid, ([], []))
                times.append(log_time)
                offsets.append(i)
            i += _RECORD.size + length
        return out

    def scan(self, topics: Iterable[str], payloads: Iterable[str], keep: Callable[[str, bytes], bool] | None = None):
        """One pass over the chunks: where every message of `topics` lies, and the data of `payloads`' messages
        (those `keep` accepts). Message indexes give times and offsets without decompressing; a chunk is
        decompressed only when it holds a message whose data is wanted.

        Returns (TopicRefs by topic, [(topic, log time ns, data)] sorted by time).
        """
        wanted = {cid: t for cid, t in self.topic_of.items() if t in set(topics) | set(payloads)}
        payload_ids = {cid for cid, t in wanted.items() if t in set(payloads)}
        refs = {t: TopicRefs() for t in set(wanted.values())}
        kept: list[tuple[str, int, bytes]] = []
        for k in range(len(self.chunk_indexes)):
            located = self._message_index(k)
            if located is None:
                located = self._walk(k)
            for cid, (times, offsets) in located.items():
                topic = wanted.get(cid)
                if topic is None or not len(times):
                    continue
                refs[topic].add(k, times, offsets)
                if cid in payload_ids:
                    for t, off in zip(np.asarray(times).tolist(), np.asarray(offsets).tolist(), strict=True):
                        data = self.message(k, off)
                        if keep is None or keep(topic, data):
                            kept.append((t, k, off, topic, data))
        kept.sort(key=lambda m: m[:3])  # by time, then file order (an episode's end before the next start)
        return refs, [(topic, t, data) for t, _, _, topic, data in kept]
