"""/tf's hand-laid foxglove.FrameTransforms (studies/recording/tf_encoding.py) are the SDK's bytes."""

import numpy as np
import pytest
from foxglove import messages as fm

from studies.recording.tf_encoding import FrameTransformsEncoder, timestamp_bytes


def _sdk(ns, names, parents, pos, quat) -> bytes:
    stamp = fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)
    return fm.FrameTransforms(
        transforms=[
            fm.FrameTransform(
                timestamp=stamp,
                parent_frame_id=parent,
                child_frame_id=name,
                translation=fm.Vector3(x=p[0], y=p[1], z=p[2]),
                rotation=fm.Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
            )
            for name, parent, p, q in zip(names, parents, pos.tolist(), quat.tolist(), strict=True)
        ]
    ).encode()


@pytest.mark.parametrize("ns", [0, 5, 3_000_000_000, 1_234_567_891_011, 302_147_483_648])
def test_timestamps_as_the_sdk_writes_them(ns):
    names, parents = ("a",), ("world",)
    pos, quat = np.array([[0.1, 0.2, 0.3]]), np.array([[1.0, 0.4, 0.5, 0.6]])
    assert FrameTransformsEncoder().encode(ns, names, parents, pos, quat) == _sdk(ns, names, parents, pos, quat)
    assert timestamp_bytes(ns) == _sdk(ns, names, parents, pos, quat)[4 : 4 + _sdk(ns, names, parents, pos, quat)[3]]


def test_messages_equal_the_sdks_with_zeros_long_names_and_many_frames():
    rng = np.random.default_rng(3)
    n = 60
    names = tuple(f"body_{k}" + "x" * (k * 3) for k in range(n))  # names past 127 bytes: two-byte lengths
    parents = tuple("world" if k % 5 == 0 else names[k - 1] for k in range(n))
    enc = FrameTransformsEncoder()
    for tick in range(40):
        pos, quat = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
        zeros = rng.random((n, 7)) < (0.3 if tick % 2 else 0.0)  # some ticks without any zero
        pos[zeros[:, :3]], quat[zeros[:, 3:]] = 0.0, -0.0
        if tick == 7:
            pos[:], quat[:] = 0.0, 0.0  # every submessage empty
        ns = tick * 50_000_000 + (tick % 3) * 1_000_000_000
        assert enc.encode(ns, names, parents, pos, quat) == _sdk(ns, names, parents, pos, quat), tick


def test_an_empty_message_and_empty_names():
    enc = FrameTransformsEncoder()
    assert enc.encode(10, (), (), np.zeros((0, 3)), np.zeros((0, 4))) == b""
    pos, quat = np.array([[1.0, 2.0, 3.0]]), np.array([[1.0, 0.0, 0.0, 0.0]])
    assert enc.encode(10, ("",), ("",), pos, quat) == _sdk(10, ("",), ("",), pos, quat)


def test_lengths_that_shrink_from_two_varint_bytes_to_one():
    # transforms of 100-160 bytes with every field present; their zeros take 9-63 bytes off: some cross 128
    names = tuple("n" * k for k in range(1, 62))
    parents = ("world",) * len(names)
    rng = np.random.default_rng(5)
    enc = FrameTransformsEncoder()
    for zeros in range(8):
        pos, quat = rng.normal(size=(len(names), 3)), rng.normal(size=(len(names), 4))
        vals = np.concatenate((pos, quat), axis=1)
        vals[:, :zeros] = 0.0
        pos, quat = vals[:, :3], vals[:, 3:]
        assert enc.encode(7, names, parents, pos, quat) == _sdk(7, names, parents, pos, quat), zeros
