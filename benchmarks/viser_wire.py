"""viser's wire format (viser 1.1.1, infra/_infra.py `_message_producer`), as the benchmarks' clients speak
it: decoding the server's frames and encoding the camera and drag messages a browser sends."""

from __future__ import annotations

SUBPROTOCOL = "viser-v1.1.1"


def decode_frame(buf: bytes):
    """A server → client frame: (messages, binary buffers, viser's send time on the monotonic clock)."""
    import msgspec
    import zstandard

    n_inner = int.from_bytes(buf[0:8], "little")
    n_packed = int.from_bytes(buf[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(buf[16 : 16 + n_packed], max_output_size=n_inner)
    payload = msgspec.msgpack.decode(inner)
    buffers, offset, view = [], 16 + n_packed, memoryview(buf)
    for length in payload["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(view[offset : offset + length])
        offset += length
    return payload["messages"], buffers, payload["timestampSec"]


def batched_positions(message, buffers):
    import numpy as np

    value = message.get("props", message.get("updates", {})).get("batched_positions")
    if not isinstance(value, dict) or "__binary_index" not in value:
        return None
    return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"]).reshape(-1, 3)


def camera_message() -> bytes:
    import msgspec

    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.2, -1.43, 1.61],
            "image_height": 650, "image_width": 1000, "fov": 0.9, "near": 0.01, "far": 100.0,
            "look_at": [0.44, 0.2, 0.86], "up_direction": [0.0, 0.0, 1.0],
        }
    )  # fmt: skip


def drag_message(phase: str, node: str, index: int, start, end) -> bytes:
    import msgspec

    return msgspec.msgpack.encode(
        {
            "type": "SceneNodeDragMessage", "phase": phase, "name": node, "instance_index": index,
            "start_position": [float(v) for v in start], "start_screen_pos": [0.5, 0.5],
            "end_position": [float(v) for v in end], "end_screen_pos": [0.5, 0.5],
            "button": "left", "modifier": None, "owner": "",
        }
    )  # fmt: skip
