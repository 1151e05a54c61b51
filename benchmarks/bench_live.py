"""Live studio: input → scene-update latency through the relay, and how many 30 Hz live sessions fit.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_live.py [--samples N] [--seconds S] [--max-sessions K]

The studio runs as it does under `dyad serve` (uvicorn, one worker) in a child process on 127.0.0.1,
with study sessions of two small protocols written for this benchmark (Katana, scripted learner,
recording and database on). The clients are in this process, over websockets, like browsers:

(a) Latency. One session whose arm holds still. The client takes hold of the red can (a Grab), and for
    each sample waits until the can hangs at rest (4 frames within 0.2 mm), waits a random 0–40 ms (a
    random phase against the publishing), and moves the target 8 cm to the other side: either as a viser
    drag update on the relayed viewer websocket (the browser's path: relay → viser → async callback →
    input queue), or as a JSON Drag on the inputs websocket (`/api/sessions/{id}/inputs/ws`). Latency =
    from just before the send to the arrival, on the relayed viewer websocket, of the first scene-update
    frame in which the can's instance (decoded from the batched positions) has moved ≥ 1 mm towards the
    new target. It contains the wait for the next
    control step (10 ms), physics responding, the wait for the next 30 Hz publish (~33 ms), viser's
    send batching, the relay, and decoding here. The frame's `timestampSec` (viser's encode time, same
    monotonic clock) splits it into "until viser sent" and "viser → client".
(b) Capacity. 1, 2, 4, 8, 10, 12, 14, 16 sessions at once (each: scripted arm moving, episodes resetting every ~3 s,
    cameras at 10 Hz, recording on, one relayed viewer client reading every frame), ~S s each after a
    1 s warm-up. A frame is late when its 30 Hz publish left more than half a frame period (16.7 ms)
    behind real time; a step is late when it ended > 5 ms behind (the Session's own count). Stops after
    the first row at or over 1 % late frames, or before a row that would overrun the time budget.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sim.gl import use_egl

use_egl()  # before anything imports MuJoCo

from viser_wire import SUBPROTOCOL, batched_positions, camera_message, decode_frame, drag_message  # noqa: E402

TOKEN = "experimenter-token-for-the-live-benchmark"
EXP = {"Authorization": f"Bearer {TOKEN}"}
CAN_XY = (0.70, 0.55)  # the red can's storage place (sim.scenarios.CAN_STORAGE), where each episode puts it
MOVED = 0.001  # [m] towards the new target, from rest: the frame reflects the input
COUNTS = (1, 2, 4, 8, 10, 12, 14, 16)  # live sessions at once, tried in this order

PROTOCOL = """
format_version = 1
name = "{name}"
version = "1"
description = "Benchmark: Katana, scripted learner."
robot = "katana"
scenario = "katana_pick_place"
seed = 0
[learner]
kind = "scripted"
carry_across_participants = true
[learner.config]
max_speed = 1.5
linger = {linger}
{waypoints}
[participants]
kind = "real"
training = 1
test = 0
[consent]
version = "1"
text = "Benchmark."
[instructions]
text = "Benchmark."
[[phases]]
name = "bench"
role = "training"
episodes = {episodes}
exploration = true
person_present = true
timeout_s = {timeout}
"""
REST = "[[learner.config.waypoints]]\narm = [0.0, 1.75, -1.75, -1.55, 0.0]\ngripper = [0.3]\n"
REACH = "[[learner.config.waypoints]]\narm = [0.0, 1.0, -1.3, -1.0, 0.0]\ngripper = [-0.2]\n"


def write_protocols(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    hold = PROTOCOL.format(name="bench_hold", linger=10_000.0, waypoints=REST, episodes=1, timeout=10_000.0)
    cycle = PROTOCOL.format(name="bench_cycle", linger=0.5, waypoints=REST + REACH + REST, episodes=500, timeout=30.0)
    (folder / "bench_hold.toml").write_text(hold)
    (folder / "bench_cycle.toml").write_text(cycle)


# -- the studio, in a child process --------------------------------------------------------------------
def serve(port: int, data: Path) -> None:
    import uvicorn

    from server.app import create_app
    from server.serve import uvicorn_config
    from server.settings import Settings

    settings = Settings(
        experimenter_token=TOKEN, data_dir=data, protocol_dir=data / "protocols", port=port,
        viser_port_start=8800, max_live_sessions=16,
    )  # fmt: skip
    uvicorn.Server(uvicorn_config(create_app(settings), settings, log_level="warning")).run()


class Studio:
    def __init__(self, data: Path):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--serve", str(self.port), str(data)],
            stdout=subprocess.DEVNULL,
            cwd=Path(__file__).resolve().parent.parent,
        )

    def __enter__(self) -> Studio:
        import httpx

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.base}/api/health", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                time.sleep(0.2)
        self.__exit__()
        raise RuntimeError("the studio did not start")

    def __exit__(self, *exc) -> None:
        self.proc.send_signal(signal.SIGTERM)  # uvicorn shuts down: every session stops, files close
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()

    def cpu_seconds(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def create(self, protocol: str) -> dict:
        import httpx

        r = httpx.post(f"{self.base}/api/sessions", json={"protocol": protocol, "start": True}, headers=EXP, timeout=60)
        r.raise_for_status()
        return r.json()

    def status(self, sid: str) -> dict:
        import httpx

        return httpx.get(f"{self.base}/api/sessions/{sid}", headers=EXP, timeout=10).json()["status"]

    def stop(self, sid: str) -> None:
        import httpx

        httpx.post(f"{self.base}/api/sessions/{sid}/stop", headers=EXP, timeout=60)

    def ws(self, path: str) -> str:
        return self.base.replace("http://", "ws://") + path


# -- (a) latency -----------------------------------------------------------------------------------------
async def latency(studio: Studio, samples: int, via: str) -> dict:
    import numpy as np
    from websockets.asyncio.client import connect

    created = studio.create("bench_hold")
    sid, token = created["id"], created["participant_token"]
    node, index, can = None, None, None
    latest: dict = {"pos": None}
    waiters: list = []
    try:
        async with connect(studio.ws(f"/s/{sid}/ws?token={token}"), subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            await ws.send(camera_message())
            while node is None:  # find the can among the draggable batches, by where it stands
                messages, buffers, _ = decode_frame(await ws.recv())
                for m in messages:
                    if m.get("type") == "BatchedMeshesMessage" and m["name"].startswith("/grabbable/"):
                        pos = batched_positions(m, buffers)
                        d = np.linalg.norm(pos[:, :2] - CAN_XY, axis=1)
                        if d.min() < 0.01:
                            node, index, can = m["name"], int(d.argmin()), pos[int(d.argmin())].copy()

            recent: list = []  # the can's last positions: it must be at rest before an input is sent

            async def reader() -> None:
                async for frame in ws:
                    messages, buffers, sent = decode_frame(frame)
                    now = time.perf_counter()
                    for m in messages:
                        if m.get("type") == "SceneNodeUpdateMessage" and m.get("name") == node:
                            pos = batched_positions(m, buffers)
                            if pos is not None:
                                latest["pos"] = pos[index].copy()
                                recent[:] = [*recent[-3:], latest["pos"]]
                                for w in list(waiters):
                                    w(latest["pos"], now, sent)

            def at_rest() -> bool:
                return len(recent) == 4 and max(np.linalg.norm(p - recent[-1]) for p in recent) < 0.0002

            task = asyncio.create_task(reader())
            inputs = None
            if via == "inputs websocket":
                inputs = await connect(studio.ws(f"/api/sessions/{sid}/inputs/ws?token={token}"))
                grab = {"kind": "grab", "body": "red_can", "point": can.tolist(), "target": can.tolist()}
                await inputs.send(json.dumps(grab))
                await inputs.recv()
            else:
                await ws.send(drag_message("start", node, index, can, can))
            base = can + np.array([-0.05, -0.05, 0.03])
            await asyncio.sleep(0.5)
            rows = []
            for i in range(samples):
                target = base + np.array([0.0, 0.04 if i % 2 else -0.04, 0.0])
                recent.clear()
                settle = time.perf_counter()
                while not at_rest() and time.perf_counter() - settle < 3.0:
                    await asyncio.sleep(0.005)
                await asyncio.sleep(random.uniform(0.0, 0.04))  # a random phase against the 30 Hz publish
                origin = latest["pos"].copy()
                direction = (target - origin) / max(np.linalg.norm(target - origin), 1e-9)
                done = asyncio.get_running_loop().create_future()

                def check(pos, now, sent, origin=origin, direction=direction, done=done) -> None:
                    if not done.done() and float((pos - origin) @ direction) >= MOVED:
                        done.set_result((now, sent))

                waiters.append(check)
                t0 = time.perf_counter()
                if inputs is not None:
                    await inputs.send(json.dumps({"kind": "drag", "target": target.tolist()}))
                else:
                    await ws.send(drag_message("update", node, index, can, target))
                try:
                    now, sent = await asyncio.wait_for(done, 2.0)
                    rows.append(((now - t0) * 1e3, (sent - t0) * 1e3, (now - sent) * 1e3))
                except TimeoutError:
                    pass
                waiters.remove(check)
                if inputs is not None:
                    await inputs.recv()  # the acknowledgement
            if inputs is not None:
                await inputs.close()
            await ws.close()  # while the reader still reads (see capacity_row)
            task.cancel()
    finally:
        studio.stop(sid)
    return {"via": via, "rows": rows, "missed": samples - len(rows)}


def pct(values, q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, round(q / 100 * (len(values) - 1)))]


# -- (b) capacity ----------------------------------------------------------------------------------------
async def capacity_row(studio: Studio, n: int, seconds: float) -> dict:
    from websockets.asyncio.client import connect

    sessions = [studio.create("bench_cycle") for _ in range(n)]
    sockets, tasks, received = [], [], [0] * n
    try:
        for k, s in enumerate(sessions):
            ws = await connect(
                studio.ws(f"/s/{s['id']}/ws?token={s['participant_token']}"), subprotocols=[SUBPROTOCOL], max_size=None
            )
            await ws.send(camera_message())
            sockets.append(ws)

            async def read(ws=ws, k=k) -> None:
                async for _ in ws:
                    received[k] += 1

            tasks.append(asyncio.create_task(read()))
        await asyncio.sleep(1.0)  # warm-up
        before = [studio.status(s["id"])["study"] for s in sessions]
        cpu0, wall0 = studio.cpu_seconds(), time.perf_counter()
        got0 = sum(received)
        await asyncio.sleep(seconds)
        after = [studio.status(s["id"])["study"] for s in sessions]
        cpu, wall = studio.cpu_seconds() - cpu0, time.perf_counter() - wall0
        got = sum(received) - got0
    finally:
        # Close while the readers still read: a reader cancelled first leaves frames unread, and the
        # server's close frame behind them would then wait out the close timeout.
        await asyncio.gather(*(ws.close() for ws in sockets), return_exceptions=True)
        for t in tasks:
            t.cancel()
        for s in sessions:
            studio.stop(s["id"])

    def delta(key: str) -> int:
        return sum(a[key] - b[key] for a, b in zip(after, before, strict=True))

    frames, ticks = delta("frames"), delta("ticks")
    return {
        "sessions": n,
        "frames": frames,
        "late_frames": delta("late_frames"),
        "ticks": ticks,
        "late_ticks": delta("late_ticks"),
        "real_time": ticks * 0.01 / (n * wall),  # simulated seconds per wall second, per session
        "cpu": 100 * cpu / wall,
        "client_frames_s": got / (n * wall),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=40, help="latency samples per input path")
    parser.add_argument("--seconds", type=float, default=8.0, help="seconds measured per session count")
    parser.add_argument("--max-sessions", type=int, default=16, help="at most this many at once (the studio's limit)")
    parser.add_argument("--budget", type=float, default=170.0, help="seconds for the whole benchmark")
    parser.add_argument("--serve", nargs=2, metavar=("PORT", "DATA"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(int(args.serve[0]), Path(args.serve[1]))
        return 0
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        write_protocols(data / "protocols")
        with Studio(data) as studio:
            results = [asyncio.run(latency(studio, args.samples, via)) for via in ("viser drag", "inputs websocket")]
            print("\n(a) input → scene-update latency through the relay [ms]\n")
            print("| input path | samples | p50 | p99 | max | until viser sent, p50 | viser → client, p50 |")
            print("|---|---|---|---|---|---|---|")
            for r in results:
                total = [row[0] for row in r["rows"]]
                print(
                    f"| {r['via']} | {len(total)} (missed {r['missed']}) | {pct(total, 50):.1f} | {pct(total, 99):.1f} "
                    f"| {max(total):.1f} | {statistics.median(row[1] for row in r['rows']):.1f} "
                    f"| {statistics.median(row[2] for row in r['rows']):.1f} |"
                )
            print(f"\n(b) live sessions at 30 Hz, {args.seconds:g} s each\n")
            print("| sessions | frames | late frames | late steps | sim s per wall s | studio CPU | client frames/s |")
            print("|---|---|---|---|---|---|---|")
            best, over, per_session = 0, False, 1.0  # [s] to open and stop one session, as last measured
            for n in [k for k in COUNTS if k <= args.max_sessions]:
                needed = args.seconds + 1.0 + per_session * n
                if time.perf_counter() - t_start + needed > args.budget:
                    print(f"(stopped before {n} sessions: the {args.budget:g} s time budget)")
                    break
                t_row = time.perf_counter()
                row = asyncio.run(capacity_row(studio, n, args.seconds))
                per_session = max(0.5, (time.perf_counter() - t_row - args.seconds - 1.0) / n)
                late = 100 * row["late_frames"] / max(row["frames"], 1)
                print(
                    f"| {n} | {row['frames']} | {row['late_frames']} ({late:.2f} %) | {row['late_ticks']} "
                    f"({100 * row['late_ticks'] / max(row['ticks'], 1):.2f} %) | {row['real_time']:.3f} "
                    f"| {row['cpu']:.0f} % | {row['client_frames_s']:.1f} |",
                    flush=True,
                )
                if late >= 1.0:
                    over = True
                    break
                best = n
            bound = "" if over else " (a lower bound: no count tried reached 1 %)"
            print(f"\nlargest session count tried with under 1 % late frames: {best}{bound}")
    print(f"benchmark wall time: {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
