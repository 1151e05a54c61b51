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

_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_RECORD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
CHUNK_CACHE = 4  # decompressed chunks kept (a seek and its neighbours)


@dataclass
class TopicRefs:
    """Where every message of one topic lies: log times [ns], chunk numbers, data offsets and sizes."""

    times: list[int] = field(default_factory=list)
    chunks: list[int] = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.array(self.times, dtype=np.int64),
            np.array(self.chunks, dtype=np.int32),
            np.array(self.offsets, dtype=np.int64),
            np.array(self.sizes, dtype=np.int64),
        )


class ChunkFile:
    """A finished MCAP opened for scanning and random access to its messages by location."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._file = open(self.path, "rb")  # noqa: SIM115 - kept open for seeks
        try:
            summary = make_reader(self._file).get_summary()
        except Exception as exc:  # the mcap reader raises several types for a torn or foreign file
            self._file.close()
            raise RecordingError(f"{self.path} is not a finished MCAP ({exc}); salvage() it first") from exc
        if summary is None or not summary.chunk_indexes:
            self._file.close()
            raise RecordingError(f"{self.path} has no summary or chunk index; salvage() it first")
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

    def message(self, chunk: int, offset: int, size: int) -> bytes:
        return self.chunk(chunk)[offset : offset + size]

    def scan(self, topics: Iterable[str], keep: Callable[[str, bytes], bool] | None = None):
        """One pass over every chunk: TopicRefs per topic, and the data of the messages `keep` wants.

        Returns (refs by topic, [(topic, log time ns, data)] in file order for kept messages).
        """
        wanted = {cid: t for cid, t in self.topic_of.items() if t in set(topics)}
        refs = {t: TopicRefs() for t in set(wanted.values())}
        kept: list[tuple[str, int, bytes]] = []
        unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
        head = _RECORD.size + _MESSAGE.size
        for k in range(len(self.chunk_indexes)):
            data = self.chunk(k)
            i, n = 0, len(data)
            while i < n:
                opcode, length = unpack_record(data, i)
                if opcode == _OP_MESSAGE:
                    cid, _, log_time, _ = unpack_message(data, i + _RECORD.size)
                    topic = wanted.get(cid)
                    if topic is not None:
                        start, size = i + head, length - _MESSAGE.size
                        r = refs[topic]
                        r.times.append(log_time)
                        r.chunks.append(k)
                        r.offsets.append(start)
                        r.sizes.append(size)
                        if keep is not None:
                            payload = data[start : start + size]
                            if keep(topic, payload):
                                kept.append((topic, log_time, payload))
                i += _RECORD.size + length
        kept.sort(key=lambda m: m[1])  # chunks may overlap in time; stable, so file order breaks ties
        return refs, kept
