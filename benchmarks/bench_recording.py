"""Session recording throughput: write rate, bytes per minute of a typical session, read-back rate."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable as `python benchmarks/...`

from sim.geometry import Pose  # noqa: E402
from studies.recording import SessionReader, SessionRecorder  # noqa: E402

N_FRAMES = 40


def _poses(t: float) -> list[Pose]:
    q = np.array([np.cos(t / 2), 0.0, 0.0, np.sin(t / 2)])
    return [Pose(f"body{k}", np.array([np.sin(t + k), np.cos(t + k), 0.01 * k]), q) for k in range(N_FRAMES)]


def _image(t: float) -> np.ndarray:
    # A smooth scene with a moving blob and a little sensor noise: compresses like a rendered frame.
    y, x = np.mgrid[0:48, 0:64]
    img = np.stack([x * 4, y * 5, np.full_like(x, 80)], axis=-1).astype(np.int16)
    img[(x - 32 - 20 * np.sin(t)) ** 2 + (y - 24) ** 2 < 60] = (200, 30, 30)
    img += np.random.default_rng(int(t)).integers(-3, 4, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def bench_transforms(folder: Path, n: int = 3000) -> float:
    poses = [_poses(i / 30) for i in range(100)]
    with SessionRecorder.open(folder / "tf.mcap", {"bench": "tf"}) as rec:
        start = time.perf_counter()
        for i in range(n):
            rec.write_transforms(i / 30, poses[i % 100])
        elapsed = time.perf_counter() - start
    return n / elapsed


def bench_session(folder: Path, seconds: int = 60) -> tuple[Path, int, float]:
    """30 Hz transforms, 1 Hz 64x48 images, 100 Hz joint_states; a chunk per simulated second."""
    path = folder / "session.mcap"
    names = [f"j{k}" for k in range(7)]
    start = time.perf_counter()
    with SessionRecorder.open(path, {"bench": "session"}) as rec:
        for step in range(seconds * 100):  # 100 Hz base clock
            t = step / 100
            q = np.sin(t + np.arange(7))
            rec.write_json("/joint_states", t, {"robot": "arm", "names": names, "position": q, "velocity": q})
            if step % 10 in (0, 3, 7):  # ~30 Hz
                rec.write_transforms(t, _poses(t))
            if step % 100 == 0:
                rec.write_image(t, "wrist", _image(t))
                if step:
                    rec.flush()  # a recording in real time ends a chunk every wall second
        count = rec.message_count
    return path, count, time.perf_counter() - start


def bench_read(path: Path) -> tuple[int, float, float]:
    with SessionReader(path) as rd:
        start = time.perf_counter()
        n = sum(1 for _ in rd.messages())
        read_s = time.perf_counter() - start
        start = time.perf_counter()
        rd.poses_at(30.0)
        index_s = time.perf_counter() - start
    return n, n / read_s, index_s


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tf_rate = bench_transforms(folder)
        path, count, write_s = bench_session(folder)
        size = path.stat().st_size
        n, read_rate, index_s = bench_read(path)
    rows = [
        (
            f"write_transforms, {N_FRAMES} frames",
            f"{tf_rate:,.0f} msg/s",
            f"{tf_rate * N_FRAMES:,.0f} poses/s",
        ),
        ("session 60 s sim: messages", f"{count:,}", f"written in {write_s:.2f} s"),
        ("session 60 s sim: file size", f"{size / 1e6:.2f} MB/min", f"{size / count:.0f} B/msg"),
        ("read back (SessionReader.messages)", f"{read_rate:,.0f} msg/s", f"{n:,} messages"),
        ("poses_at first call (builds /tf index)", f"{index_s * 1e3:.0f} ms", "later calls ~µs"),
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))


if __name__ == "__main__":
    main()
