"""Rebuild a recording cut short by a crash (SIGKILL, power loss) into a finished, indexed MCAP in place."""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.exceptions import InvalidMagic, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from studies.recording import channels as ch
from studies.recording.errors import RecordingError

# What a torn tail can raise while being parsed: short reads, absurd lengths, bad CRCs (ValueError),
# truncated integers, undecompressible chunks.
_TORN = (McapError, ValueError, struct.error, EOFError, zstandard.ZstdError)
MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first 8 bytes of every MCAP file, cut off or not


@dataclass(frozen=True)
class SalvageReport:
    """What salvage() found: messages now readable, the newest message time [s], whether it rebuilt."""

    messages_recovered: int
    last_time: float | None
    was_truncated: bool


def is_mcap(path: str | os.PathLike) -> bool:
    """Whether the file begins with MCAP's magic bytes: a recording, finished or cut off by a crash."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def not_mcap_message(path: str | os.PathLike) -> str:
    return f"{path} is not an MCAP recording (it does not begin with MCAP's magic bytes); give a session's .mcap file"


def unreadable_message(path: str | os.PathLike, problem: object) -> str:
    """Why the indexed reader refused `path`, in a user's words: not a recording at all, or one cut off."""
    if not is_mcap(path):
        return not_mcap_message(path)
    return f"{path} was cut off (a crash?): {problem}; repair it in place with `dyad review {path} --salvage`"


def is_finished(path: str | os.PathLike) -> bool:
    """Whether the default (indexed) reader accepts the file: it has a valid footer and summary."""
    with open(path, "rb") as f:
        try:
            return make_reader(f).get_summary() is not None
        except _TORN:
            return False


def salvage(path: str | os.PathLike) -> SalvageReport:
    """Make the recording at `path` readable by the indexed reader; leave a finished file untouched.

    Only call this once the writing process has exited: the file is replaced, not appended to.
    """
    path = Path(path)
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except _TORN:
            summary = None
    if summary is not None:
        stats = summary.statistics
        if stats is None:
            return SalvageReport(0, None, False)
        last = stats.message_end_time / 1e9 if stats.message_count else None
        return SalvageReport(stats.message_count, last, False)

    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".salvage")
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out, open(path, "rb") as src:
            count, last_ns = _copy_complete_records(src, out)
            out.flush()
            os.fsync(out.fileno())
        shutil.copymode(path, tmp)  # mkstemp makes 0600 files; keep the recording's permissions
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)  # make the rename itself durable
    return SalvageReport(count, None if last_ns is None else last_ns / 1e9, True)


def _copy_complete_records(src: BinaryIO, out: BinaryIO) -> tuple[int, int | None]:
    """Stream every complete record of `src` into a new finished MCAP on `out`.

    A chunk is yielded only once it is read whole (and its CRC checks), so the scan stops at the
    last complete chunk; schemas and channels precede their messages, so one pass is enough.
    """
    records = StreamReader(src, validate_crcs=True).records
    try:
        first = next(records)
    except (InvalidMagic, *_TORN) as exc:
        raise RecordingError(f"{getattr(src, 'name', 'file')} is not an MCAP file, nothing to salvage: {exc}") from exc
    if not isinstance(first, Header):
        raise RecordingError("MCAP file does not start with a header record; nothing to salvage")
    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile=first.profile, library=first.library)
    schema_ids: dict[int, int] = {0: 0}  # old id -> new id; the Writer numbers records itself
    channel_ids: dict[int, int] = {}
    count, last_ns = 0, None
    try:
        for rec in records:
            if isinstance(rec, Message):
                new_id = channel_ids.get(rec.channel_id)
                if new_id is None:
                    continue  # its channel record was lost: the message cannot be interpreted
                writer.add_message(new_id, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                count += 1
                last_ns = rec.log_time if last_ns is None else max(last_ns, rec.log_time)
            elif isinstance(rec, Schema):
                if rec.id not in schema_ids:
                    schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_ids and rec.schema_id in schema_ids:
                    channel_ids[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schema_ids[rec.schema_id], dict(rec.metadata)
                    )
            elif isinstance(rec, Metadata):
                if rec.name != ch.METADATA_SALVAGE:  # salvaged twice: keep a single marker
                    writer.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            # Indexes, statistics and summary records are rebuilt by the writer.
    except _TORN:
        pass  # the torn tail: everything before it is already copied
    writer.add_metadata(ch.METADATA_SALVAGE, {"recovered": "true"})
    writer.finish()
    return count, last_ns


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
