"""`dyad export` of a 1-hour session: throughput (frames per second) and peak memory, per format.

The session is synthesised with the studio's own writer (SessionRecorder) at the rates a session records
(studies/run/session_log.py LogRates): joint states at 50 Hz (one LeRobot frame each), 12 moving bodies on
/tf at 20 Hz, an 80x60 camera at 1 Hz, and per minute one episode in which the person takes the wrist for
20 s (a grab and 100 Hz drags: kinesthetic teaching) and shows the card for 2 s. Its rows go into a
`dyad.db` beside it, as `dyad run` leaves them. Each measurement runs in a fresh process, whose peak
resident memory (ru_maxrss) is reported; the baseline, measured in the same run, is reading every
message of the same recording with SessionReader and nothing else. A session a tenth as long is
exported too: bounded memory shows as the same peak for both.

    python benchmarks/bench_export.py [--minutes 60]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable as `python benchmarks/...`

from sim.geometry import Pose  # noqa: E402
from studies.recording import SessionRecorder  # noqa: E402
from studies.storage.database import open_database  # noqa: E402

NAMES = ["katana_j1", "katana_j2", "katana_j3", "katana_j4", "katana_j5", "katana_finger_left"]
EPISODE_S = 60
TASKS = ("read", "lerobot", "bids", "parquet")


def _image(t: float) -> np.ndarray:
    y, x = np.mgrid[0:60, 0:80]
    img = np.stack([x * 3, y * 4, np.full_like(x, 90)], axis=-1).astype(np.int16)
    img[(x - 40 - 25 * np.sin(t / 7)) ** 2 + (y - 30) ** 2 < 80] = (200, 30, 30)
    img += np.random.default_rng(int(t)).integers(-3, 4, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def synthesise(folder: Path, minutes: int) -> int:
    """A `dyad run`-like folder with one session of `minutes`; returns its joint states (frames)."""
    folder.mkdir(parents=True)
    mcap = folder / "bench_P01_s1.mcap"
    meta = {"session_id": "1", "study": "bench", "participant": "P01", "protocol": "bench", "protocol_hash": "0" * 64,
            "scenario": "katana_pick_place", "learner": "cognitive_map"}  # fmt: skip
    frames = 0
    prefix = b'{"robot":"katana","names":' + json.dumps(NAMES).encode() + b',"position":['
    with SessionRecorder.open(mcap, meta) as rec:
        for step in range(minutes * 60 * 100):  # the 100 Hz control clock
            t = round(step / 100 + 0.01, 2)
            in_episode = t % EPISODE_S
            if step % (EPISODE_S * 100) == 0:
                rec.write_json("/study/events", t, {"event": "episode_start", "phase": "teach", "trial": step})
            if 10 <= in_episode < 30:  # the person guides the arm by the wrist
                if abs(in_episode - 10) < 1e-6:
                    grab = {"kind": "grab", "body": "katana_link5", "point": [0.3, 0.0, 1.3], "target": [0.3, 0.0, 1.3]}
                    rec.write_json("/human_inputs", t, {"participant": "P01", **grab})
                else:
                    rec.write_json("/human_inputs", t, {"participant": "P01", "kind": "drag",
                                                        "target": [0.3, 0.1 * np.sin(t), 1.3]})  # fmt: skip
            elif abs(in_episode - 30) < 1e-6:
                rec.write_json("/human_inputs", t, {"participant": "P01", "kind": "release"})
            if abs(in_episode - 40) < 1e-6:
                rec.write_json("/human_inputs", t, {"participant": "P01", "kind": "show_card", "colour": "white"})
            if abs(in_episode - 42) < 1e-6:
                rec.write_json("/human_inputs", t, {"participant": "P01", "kind": "hide_card"})
            if step % 2 == 0:
                q = np.sin(t + np.arange(6))
                body = ",".join(map(repr, q.tolist())) + '],"velocity":[' + ",".join(map(repr, (0.1 * q).tolist()))
                body += '],"command":[' + ",".join(map(repr, (q + 0.01).tolist()))  # the servos' targets
                rec.write_json_bytes("/joint_states", t, prefix + body.encode() + b"]}")
                frames += 1
            if step % 5 == 0:
                quat = np.array([np.cos(t / 2), 0.0, 0.0, np.sin(t / 2)])
                rec.write_transforms(t, [Pose(f"katana_link{k}", np.array([np.sin(t + k), 0.0, 0.1 * k]), quat)
                                         for k in range(12)])  # fmt: skip
            if step % 10 == 0 and step % 50 == 0:
                rec.write_json("/learner/decisions", t, {"learner": "cognitive_map", "decision": "state_changed"})
            if step % 100 == 0:
                rec.write_image(t, "pickup_camera", _image(t))
    db = open_database(f"sqlite:///{folder / 'dyad.db'}")
    study = db.create_study("bench", "bench", "0" * 64, "1")
    person = db.add_participant(study.id, "P01", "training", profile="kinesthetic_teacher")
    session = db.create_session(person.id, 0, "0" * 64)
    db.update_session_status(session.id, "running", mcap_path=str(mcap))
    for k in range(minutes * 60 // EPISODE_S):
        db.add_episode(session.id, k, "teach", k * EPISODE_S, (k + 1) * EPISODE_S, "box1", 1.0, True)
    db.update_session_status(session.id, "completed")
    db.close()
    return frames


def child(task: str, source: Path, out: Path) -> None:
    """One measurement in this fresh process: its seconds and peak memory, as JSON on stdout. Modules are
    imported first, so the time is the work's (the imports add about a second to a `dyad export`)."""
    from studies.export import export
    from studies.export.bids import export_bids  # noqa: F401
    from studies.export.lerobot import export_lerobot  # noqa: F401
    from studies.export.parquet_tables import export_parquet  # noqa: F401
    from studies.export.video import CameraVideo  # noqa: F401
    from studies.recording.reader import SessionReader

    start = time.perf_counter()
    if task == "read":
        [mcap] = source.glob("*.mcap")
        with SessionReader(mcap) as rd:
            n = sum(1 for _ in rd.messages())
    else:
        export(source, task, out)
        n = 0
    seconds = time.perf_counter() - start
    print(
        json.dumps(
            {"seconds": seconds, "messages": n, "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
        )
    )


def measure(task: str, source: Path, out: Path) -> dict:
    argv = [sys.executable, __file__, "--child", task, str(source), str(out)]
    done = subprocess.run(argv, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=60)
    parser.add_argument("--child", nargs=3, metavar=("TASK", "SOURCE", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child[0], Path(args.child[1]), Path(args.child[2]))
        return
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for minutes in (args.minutes, max(1, args.minutes // 10)):
            start = time.perf_counter()
            frames = synthesise(Path(tmp) / f"s{minutes}", minutes)
            size = sum(p.stat().st_size for p in (Path(tmp) / f"s{minutes}").glob("*.mcap"))
            print(f"{minutes} min session: {frames:,} frames, {size / 1e6:.1f} MB MCAP, "
                  f"synthesised in {time.perf_counter() - start:.1f} s", flush=True)  # fmt: skip
            base = None
            for task in TASKS:
                r = measure(task, Path(tmp) / f"s{minutes}", Path(tmp) / f"out{minutes}" / task)
                base = base or r
                rows.append((minutes, task, frames / r["seconds"], r["seconds"], r["maxrss_mb"], base))
                print(f"  {task:<8} {frames / r['seconds']:>10,.0f} frames/s  {r['seconds']:6.1f} s  "
                      f"{r['maxrss_mb']:6.0f} MB peak  (x{base['seconds'] / r['seconds']:.2f} of the read's speed, "
                      f"x{r['maxrss_mb'] / base['maxrss_mb']:.2f} of its memory)", flush=True)  # fmt: skip
        long_, short = args.minutes, max(1, args.minutes // 10)
        peak = {(m, t): mem for m, t, _, _, mem, _ in rows}
        for task in TASKS[1:]:
            print(f"peak memory {task}: {long_} min / {short} min = x{peak[(long_, task)] / peak[(short, task)]:.2f}")


if __name__ == "__main__":
    main()
