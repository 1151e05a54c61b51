"""Review of a one-hour recording: time to open it and to seek to any point, against a plain mcap read.

The file is synthesised with the real writer (`SessionRecorder`) at a session's real rates, on the real
Katana scene: the scene once, /tf at 20 Hz (static bodies once, the moving ones every frame), joint
states at 50 Hz, a 64x48 camera image at 1 Hz, drags at 100 Hz for a fifth of the time, a grab, card
and release every 30 s, ~1.3 learner decisions a second (pick_and_place's rate, with its payloads), an
episode every 30 s, and a chunk flushed every simulated second (as a live session's writer does).

Baselines measured in the same run: a plain sequential read of every message with the `mcap` library's
reader, and `SessionReader.poses_at` (which decodes all of /tf on its first call).

    .venv/bin/python benchmarks/bench_review.py [--minutes 60] [--seeks 200]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable as `python benchmarks/...`

from sim.geometry import Pose  # noqa: E402
from sim.inputs import Drag, Grab, Release, ShowCard, input_to_dict  # noqa: E402
from studies.recording import SessionReader, SessionRecorder  # noqa: E402
from studies.recording import channels as ch  # noqa: E402
from studies.review.timeline_index import TimelineIndex  # noqa: E402


def synthesise(path: Path, seconds: int) -> int:
    """Write a `seconds`-long session to `path`; returns the message count."""
    from sim.world import World, WorldConfig

    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 0)
    geoms, poses0 = world.geometry(), world.poses()
    moving = [p.name for p in world.poses(moving_only=True)]
    world.close()
    rng = np.random.default_rng(0)
    names = [f"katana_joint{k}" for k in range(1, 7)]
    meta = {"session_id": "bench", "scenario": "katana_pick_place", "protocol": "bench", "learner": "cognitive_map"}
    image = rng.integers(0, 255, size=(48, 64, 3), dtype=np.uint8)
    image[:, :] = (image // 8) + np.array([90, 70, 50], dtype=np.uint8)  # smooth-ish, compresses like a frame
    with SessionRecorder.open(path, meta, overwrite=True) as rec:
        rec.write_scene(0.0, geoms)
        rec.write_transforms(0.0, poses0)
        base = {p.name: p for p in poses0 if p.name in moving}
        for step in range(seconds * 100):  # the 100 Hz control clock
            t = step / 100
            if step % 2 == 0:  # 50 Hz joint states
                q = np.sin(t + np.arange(6))
                rec.write_json(
                    ch.TOPIC_JOINT_STATES, t, {"robot": "katana", "names": names, "position": q, "velocity": q}
                )
            if step % 5 == 0:  # 20 Hz transforms of the moving bodies
                off = np.array([0.05 * np.sin(t), 0.05 * np.cos(t), 0.0])
                rec.write_transforms(t, [Pose(n, base[n].pos + off, base[n].quat) for n in moving])
            if step % 100 == 0:
                rec.write_image(t, "pickup_camera", image)
            phase = t % 30.0
            if step % 3000 == 0:
                rec.write_json(
                    ch.TOPIC_STUDY_EVENTS, t, {"event": "episode_start", "phase": "train", "trial": step // 3000}
                )
            if step % 3000 == 2999:
                details = {"outcome": "box1", "reward": 1.0}
                rec.write_json(ch.TOPIC_STUDY_EVENTS, t, {"event": "episode_end", "phase": "train", "details": details})
            if step % 3000 == 100:
                grab = Grab("red_can", (0.7, 0.55, 0.8), (0.7, 0.55, 0.8))
                rec.write_json(ch.TOPIC_HUMAN_INPUTS, t, {"participant": "P01", **input_to_dict(grab)})
            elif 1.0 < phase < 7.0:
                rec.write_json(ch.TOPIC_HUMAN_INPUTS, t, {"participant": "P01", **input_to_dict(Drag((0.7, 0.5, 0.9)))})
            elif step % 3000 == 700:
                for e in (Release(), ShowCard("white")):
                    rec.write_json(ch.TOPIC_HUMAN_INPUTS, t, {"participant": "P01", **input_to_dict(e)})
            if rng.random() < 0.013:  # ~1.3 decisions a second
                potentials = {f"{k}->{k + 1}": float(rng.random()) for k in range(int(rng.integers(1, 4)))}
                details = {"event": "state_changed", "state": int(step % 97), "goal": "red", "reward": False,
                           "selected": next(iter(potentials)), "potentials": potentials, "n_states": 97}  # fmt: skip
                rec.write_json(ch.TOPIC_LEARNER_DECISIONS, t, {"learner": "cognitive_map", "decision": "state_changed",
                                                              "details": details})  # fmt: skip
            if step % 100 == 99:
                rec.flush()  # a chunk per second, as a live session's writer makes
        return rec.message_count


def plain_read(path: Path) -> tuple[int, float]:
    from mcap.reader import make_reader

    start = time.perf_counter()
    with open(path, "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    return n, time.perf_counter() - start


def percentiles(xs: list[float]) -> str:
    a = np.array(xs) * 1e3
    return f"p50 {np.percentile(a, 50):.2f} ms, p99 {np.percentile(a, 99):.2f} ms, max {a.max():.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--seeks", type=int, default=200)
    args = parser.parse_args()
    seconds = int(args.minutes * 60)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.mcap"
        start = time.perf_counter()
        count = synthesise(path, seconds)
        write_s = time.perf_counter() - start
        size = path.stat().st_size / 1e6
        print(f"synthesised {seconds} s: {count} messages, {size:.1f} MB, written in {write_s:.1f} s")

        n, plain_s = plain_read(path)
        print(f"baseline, plain sequential mcap read of every message: {plain_s:.2f} s ({n / plain_s:,.0f} msg/s)")
        with SessionReader(path) as reader:
            start = time.perf_counter()
            reader.poses_at(seconds / 2)
            poses_s = time.perf_counter() - start
        print(f"baseline, SessionReader.poses_at first call (decodes all /tf): {poses_s:.2f} s")

        start = time.perf_counter()
        index = TimelineIndex.open(path)
        open_s = time.perf_counter() - start
        print(f"open (TimelineIndex.open): {open_s:.2f} s = {open_s / plain_s:.2f} x the plain read; "
              f"{len(index.markers)} markers, {len(index.decisions)} decisions")  # fmt: skip

        rng = np.random.default_rng(1)
        targets = rng.uniform(index.start, index.end, size=args.seeks)
        times = []
        for t in targets:
            s = time.perf_counter()
            index.poses_at(t)
            index.image_at("pickup_camera", t)
            index.decision_at(t)
            index.inputs_until(t)
            index.reward_series(t)
            times.append(time.perf_counter() - s)
        print(f"seek to a random time (poses, image, decision, inputs, reward): {percentiles(times)}; "
              f"p99 = {np.percentile(times, 99) / plain_s:.4f} x the plain read")  # fmt: skip

        from server.review.registry import free_port
        from server.review.viewer import ReviewViewer

        viewer = ReviewViewer(index, port=free_port())
        try:
            shown = []
            for t in targets[: min(50, len(targets))]:
                s = time.perf_counter()
                viewer.seek(t)
                shown.append(time.perf_counter() - s)
            print(f"seek in the review viewer (scene + every panel sent): {percentiles(shown)} "
                  f"(target: under 1 s)")  # fmt: skip
        finally:
            viewer.close()


if __name__ == "__main__":
    main()
