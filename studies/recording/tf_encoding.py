"""/tf's foxglove.FrameTransforms messages encoded from arrays, byte for byte as foxglove-sdk encodes them.

Building one `FrameTransform` (with its Timestamp, Vector3 and Quaternion) a body, 49 bodies at 20 Hz, was
most of the recording's cost. A message's layout (names, parents) stays the same from tick to tick, so it
is laid out once: a template of bytes with every field present, and the offsets of the timestamp, of
each double and of the lengths in it; each message is the template with the tick's bytes scattered in.

The SDK writes proto3: a double equal to 0 (or -0) and a timestamp's zero seconds or nanos are left out,
while the submessages themselves (timestamp, translation, rotation) are always written, empty or not;
strings are left out when empty. A tick with zeros (bodies at their parent's origin, a hinge's quaternion
components that round to 0: the pattern changes from tick to tick) drops those fields' 9 bytes and
shortens the lengths that hold them, in whole-array operations. tests/test_recording_tf.py checks the
bytes against the SDK's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TRANSLATION_TAGS = (0x09, 0x11, 0x19)  # Vector3 x, y, z: fields 1-3, wire type 1 (64-bit)
_ROTATION_TAGS = (0x09, 0x11, 0x19, 0x21)  # Quaternion x, y, z, w


def varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b, n = n & 0x7F, n >> 7
        if not n:
            out.append(b)
            return bytes(out)
        out.append(b | 0x80)


def timestamp_bytes(ns: int) -> bytes:
    """The inside of a google.protobuf.Timestamp of `ns` nanoseconds (seconds, nanos; zeros left out)."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return (b"\x08" + varint(sec) if sec else b"") + (b"\x10" + varint(nsec) if nsec else b"")


def _field(tag: int, payload: bytes) -> bytes:
    return bytes((tag,)) + varint(len(payload)) + payload


@dataclass(frozen=True)
class _Layout:
    template: np.ndarray  # uint8: the whole message with every field present, zeros where a tick's bytes go
    ts_idx: np.ndarray  # (N, L) offsets of each transform's timestamp bytes
    val_idx: np.ndarray  # (N * 7 * 8,) offsets of the doubles' bytes, row-major over (N, 7)
    field_bytes: np.ndarray  # (N, 7, 9) offsets of each double's field: its tag and its 8 bytes
    sub_len_at: np.ndarray  # (N, 2) offsets of the translation's and rotation's lengths (one byte: <= 36)
    rec_len: np.ndarray  # (N,) each transform's length with every field present
    one_byte: np.ndarray  # rows whose length is one varint byte: that byte's offset is len_at[one_byte]
    two_bytes: np.ndarray  # rows whose length takes two (128 to 16383 bytes)
    len_at: np.ndarray  # (N,) offset of each transform's length


def _layout(names: tuple[str, ...], parents: tuple[str, ...], ts_len: int) -> _Layout:
    msg, ts_idx, field_at, sub_len_at, rec_len, len_at, len_size = bytearray(), [], [], [], [], [], []
    for name, parent in zip(names, parents, strict=True):
        rec, fields, subs = bytearray(b"\x0a" + varint(ts_len)), [], []
        ts_at = len(rec)
        rec += bytes(ts_len)
        for tag, text in ((0x12, parent), (0x1A, name)):
            if text:
                rec += _field(tag, text.encode())
        for tag, tags in ((0x22, _TRANSLATION_TAGS), (0x2A, _ROTATION_TAGS)):
            rec.append(tag)
            subs.append(len(rec))
            rec += varint(9 * len(tags))
            for t in tags:
                fields.append(len(rec))
                rec.append(t)
                rec += bytes(8)
        size = varint(len(rec))
        if len(size) > 2:
            raise ValueError(f"a transform of {len(rec)} bytes (frame {name!r}): names too long for /tf")
        len_at.append(len(msg) + 1)
        msg += b"\x0a" + size
        base = len(msg)
        msg += rec
        ts_idx.append(np.arange(base + ts_at, base + ts_at + ts_len))
        field_at.append([base + f for f in fields])
        sub_len_at.append([base + f for f in subs])
        rec_len.append(len(rec))
        len_size.append(len(size))
    field = np.array(field_at, dtype=np.intp).reshape(-1, 7)
    sizes = np.array(len_size)
    return _Layout(
        template=np.frombuffer(bytes(msg), np.uint8).copy(),
        ts_idx=np.array(ts_idx, np.intp).reshape(len(names), ts_len),
        val_idx=(field.reshape(-1, 1) + np.arange(1, 9)).ravel(),
        field_bytes=field[:, :, None] + np.arange(9),
        sub_len_at=np.array(sub_len_at, dtype=np.intp).reshape(-1, 2),
        rec_len=np.array(rec_len, dtype=np.intp),
        one_byte=np.flatnonzero(sizes == 1),
        two_bytes=np.flatnonzero(sizes == 2),
        len_at=np.array(len_at, dtype=np.intp),
    )


# the doubles' fields in the translation (x, y, z), in the rotation (x, y, z, w) and in the transform
_COUNTS = np.array([[1, 0, 1]] * 3 + [[0, 1, 1]] * 4, dtype=np.intp)
_SUB_LENGTHS = np.array([9 * 3, 9 * 4], dtype=np.intp)  # with every field present


class FrameTransformsEncoder:
    """foxglove.FrameTransforms bytes of frames in their parents: the layouts kept per frame list."""

    def __init__(self) -> None:
        self._layouts: dict[tuple, dict[int, _Layout]] = {}

    def encode(
        self, ns: int, names: tuple[str, ...], parents: tuple[str, ...], pos: np.ndarray, quat: np.ndarray
    ) -> bytes:
        """One message: `ns` the timestamp of every transform, pos (N, 3) and quat (N, 4, wxyz) each frame's
        pose in its parent's frame."""
        if not names:
            return b""
        vals = np.empty((len(names), 7))
        vals[:, :3], vals[:, 3:6], vals[:, 6] = pos, quat[:, 1:], quat[:, 0]  # Quaternion is x, y, z, w
        ts = timestamp_bytes(ns)
        layouts = self._layouts.setdefault((names, parents), {})
        lay = layouts.get(len(ts))
        if lay is None:
            lay = layouts[len(ts)] = _layout(names, parents, len(ts))
        buf = lay.template.copy()
        if ts:
            buf[lay.ts_idx] = np.frombuffer(ts, np.uint8)
        buf[lay.val_idx] = vals.astype("<f8", copy=False).view(np.uint8).ravel()
        zero = vals == 0.0
        if not zero.any():
            return buf.tobytes()
        # proto3 leaves the zero doubles out: drop their fields, shorten the lengths around them
        keep = np.ones(len(buf), bool)
        keep[lay.field_bytes[zero]] = False
        dropped = 9 * (zero.view(np.uint8) @ _COUNTS)  # bytes out of the translation, the rotation, the transform
        buf[lay.sub_len_at] = _SUB_LENGTHS - dropped[:, :2]
        size = lay.rec_len - dropped[:, 2]
        buf[lay.len_at[lay.one_byte]] = size[lay.one_byte]
        if len(lay.two_bytes):
            n, at = size[lay.two_bytes], lay.len_at[lay.two_bytes]
            big = n >= 128
            buf[at] = np.where(big, (n & 0x7F) | 0x80, n)
            buf[at + 1] = n >> 7
            keep[at[~big] + 1] = False  # now one byte long
        return buf[keep].tobytes()
