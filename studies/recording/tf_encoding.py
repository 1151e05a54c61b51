"""/tf's foxglove.FrameTransforms messages encoded from arrays, byte for byte as foxglove-sdk encodes them.

Building one `FrameTransform` (with its Timestamp, Vector3 and Quaternion) a body, 49 bodies at 20 Hz, was
most of the recording's cost. A message's layout (names, parents, which fields are present) stays the
same from tick to tick, so it is laid out once: a template of bytes and the offsets of the timestamp and
of each double in it; each message is then the template with the tick's bytes scattered in.

The SDK writes proto3: a double equal to 0 (or -0) and a timestamp's zero seconds or nanos are left out,
while the submessages themselves (timestamp, translation, rotation) are always written, empty or not;
strings are left out when empty. The layout follows the same rules, so it depends on which values are
zero: a layout per zero pattern (few: the bodies whose pose in their parent has exact zeros keep them).
tests/test_recording_tf.py checks the bytes against the SDK's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TRANSLATION_TAGS = (0x09, 0x11, 0x19)  # Vector3 x, y, z: fields 1-3, wire type 1 (64-bit)
_ROTATION_TAGS = (0x09, 0x11, 0x19, 0x21)  # Quaternion x, y, z, w
_MAX_LAYOUTS = 256  # zero patterns kept per frame list; past it the cache starts again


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
    template: np.ndarray  # uint8: the whole message, zeros where the tick's bytes go
    ts_idx: np.ndarray  # (N, L) offsets of each transform's timestamp bytes
    val_idx: np.ndarray  # (M * 8,) offsets of the present doubles' bytes, row-major over (N, 7)


def _layout(names: tuple[str, ...], parents: tuple[str, ...], ts_len: int, zero: np.ndarray) -> _Layout:
    msg, ts_idx, val_idx = bytearray(), [], []
    for k, (name, parent) in enumerate(zip(names, parents, strict=True)):
        rec, vals = bytearray(b"\x0a" + varint(ts_len)), []
        ts_at = len(rec)
        rec += bytes(ts_len)
        for tag, text in ((0x12, parent), (0x1A, name)):
            if text:
                rec += _field(tag, text.encode())
        for tag, tags, cols in ((0x22, _TRANSLATION_TAGS, range(3)), (0x2A, _ROTATION_TAGS, range(3, 7))):
            present = [(t, c) for t, c in zip(tags, cols, strict=True) if not zero[k, c]]
            rec += bytes((tag,)) + varint(9 * len(present))
            for t, _ in present:
                rec.append(t)
                vals.append(len(rec))
                rec += bytes(8)
        msg += b"\x0a" + varint(len(rec))
        base = len(msg)
        msg += rec
        ts_idx.append(np.arange(base + ts_at, base + ts_at + ts_len))
        val_idx.extend(base + v for v in vals)
    offsets = np.asarray(val_idx, dtype=np.intp).reshape(-1, 1) + np.arange(8)
    return _Layout(np.frombuffer(bytes(msg), np.uint8).copy(), np.array(ts_idx, np.intp).reshape(len(names), ts_len),
                   offsets.ravel())  # fmt: skip


class FrameTransformsEncoder:
    """foxglove.FrameTransforms bytes of frames in their parents: the layouts kept per frame list."""

    def __init__(self) -> None:
        self._layouts: dict[tuple, dict[tuple[int, bytes], _Layout]] = {}

    def encode(
        self, ns: int, names: tuple[str, ...], parents: tuple[str, ...], pos: np.ndarray, quat: np.ndarray
    ) -> bytes:
        """One message: `ns` the timestamp of every transform, pos (N, 3) and quat (N, 4, wxyz) each frame's
        pose in its parent's frame."""
        if not names:
            return b""
        vals = np.empty((len(names), 7))
        vals[:, :3], vals[:, 3:6], vals[:, 6] = pos, quat[:, 1:], quat[:, 0]  # Quaternion is x, y, z, w
        zero = vals == 0.0
        ts = timestamp_bytes(ns)
        layouts = self._layouts.setdefault((names, parents), {})
        key = (len(ts), zero.tobytes())
        lay = layouts.get(key)
        if lay is None:
            if len(layouts) >= _MAX_LAYOUTS:
                layouts.clear()
            lay = layouts[key] = _layout(names, parents, len(ts), zero)
        buf = lay.template.copy()
        if ts:
            buf[lay.ts_idx] = np.frombuffer(ts, np.uint8)
        present = vals[~zero] if zero.any() else vals.ravel()
        buf[lay.val_idx] = present.astype("<f8", copy=False).view(np.uint8)
        return buf.tobytes()
