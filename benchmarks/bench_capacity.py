"""Live study sessions at once: late frames, the API's answers while one is flooded, scaling with cores, a soak.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_capacity.py --sessions 20              # ~2 min
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_capacity.py --scaling                  # ~6 min
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_capacity.py --sessions 20 --soak 600   # ~12 min

The studio runs as under `dyad serve` (uvicorn, one worker, session hosts: the studio's default) in a child
process, pinned with `taskset` to `--cpus` when given; the clients are in this process, like browsers
elsewhere. Each session is a `pick_and_place` study session (cognitive-map learner, the pickup camera at
10 Hz, MCAP recording and database on), started, with one relayed viewer client reading every frame.

- `--sessions N`: first 1 session (the baseline, in the same run), then N; over `--seconds` each, after a
  warm-up: late frames and late steps (the sessions' own counts: a frame is late when the step that was to
  show it ended more than 16.7 ms behind real time, a step more than 5 ms), the studio's CPU (its process
  tree) per session, `/api/health` every 20 ms (p50, p99, max), and then the same window with one session
  flooded: every second a flood of 2,000 drags sent as fast as the socket takes them, on its inputs
  websocket and on its relayed viewer websocket in turn (the studio drops what is over a connection's rate
  and closes it); the late counts of that row leave the flooded session out. Ratios are against the
  baseline row.
- `--scaling`: for 1 core and for 2 (`taskset -c 0`, `-c 0,1`), sessions added two at a time until late
  frames reach 1 %: the largest count under it on each, and their ratio.
- `--soak S`: N sessions for S seconds; every `--every` s the resident memory (VmRSS) of the app and of its
  hosts, and that interval's late frames: growth from the first sample to the last, and the late fraction
  of the first third against the last (drift).
`--teach` (with any of them): every client also holds its red can and moves it round a 4 cm circle, 30
drag updates a second, so the scene moves every frame (the others rest: nobody teaches them).
Every row prints the load average beside it: the machine is shared, so compare rows of one run.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_live  # noqa: E402  (the protocols, the studio's client side)
import viser_wire  # noqa: E402  (viser's wire format)
from bench_session_cost import tree_cpu_s  # noqa: E402

PROTOCOL = "pick_and_place"
LATE = 0.01  # late frames at or over this fraction: over capacity
FLOOD = 2000  # drags a flood sends on one connection
FLOOD_EVERY = 1.0  # [s] from one flood's start to the next
TEACH_HZ = 30  # drag updates a second of a teaching client (`--teach`)


def serve(port: int, data: Path) -> None:
    import uvicorn

    from server.app import create_app
    from server.serve import uvicorn_config
    from server.settings import Settings

    settings = Settings(
        experimenter_token=bench_live.TOKEN, data_dir=data, protocol_dir=data / "protocols", port=port,
        viser_port_start=8800, max_live_sessions=64,
    )  # fmt: skip
    uvicorn.Server(uvicorn_config(create_app(settings), settings, log_level="warning")).run()


class Studio(bench_live.Studio):
    def __init__(self, data: Path, cpus: str | None = None):  # this file's child, pinned to `cpus`
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        pin = ["taskset", "-c", cpus] if cpus else []
        self.proc = subprocess.Popen(
            [*pin, sys.executable, __file__, "--serve", str(self.port), str(data)],
            stdout=subprocess.DEVNULL,
            cwd=Path(__file__).resolve().parent.parent,
        )


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


class Sessions:
    """Started sessions, each with a relayed viewer client reading every frame (in this event loop); with
    `teach`, each client also holds its red can and moves it round a 4 cm circle at TEACH_HZ (a person
    handing an object over: the scene moves every frame, an input arrives every few steps)."""

    def __init__(self, studio: Studio, teach: bool = False):
        self.studio, self.ids, self.tokens, self._sockets, self._tasks = studio, [], [], [], []
        self.received, self.teach = 0, teach

    async def add(self, n: int) -> None:
        from websockets.asyncio.client import connect

        # One after another: sessions of one protocol created at once race for its participant row
        # (a UNIQUE constraint failure in the records, seen here).
        for _ in range(n):
            s = await asyncio.to_thread(self.studio.create, PROTOCOL)
            url = self.studio.ws(f"/s/{s['id']}/ws?token={s['participant_token']}")
            ws = await connect(url, subprotocols=[viser_wire.SUBPROTOCOL], max_size=None)
            await ws.send(viser_wire.camera_message())
            can = await _find_can(ws) if self.teach else None
            self.ids.append(s["id"])
            self.tokens.append(s["participant_token"])
            self._sockets.append(ws)
            self._tasks.append(asyncio.create_task(self._read(ws)))
            if can is not None:
                self._tasks.append(asyncio.create_task(_teach(ws, *can)))

    async def _read(self, ws) -> None:
        async for _ in ws:
            self.received += 1

    async def counts(self, skip: int = 0) -> dict:
        """Summed counts of the sessions but the first `skip` (a flooded one)."""
        status = await asyncio.gather(*(asyncio.to_thread(self.studio.status, sid) for sid in self.ids[skip:]))
        keys = ("ticks", "late_ticks", "frames", "late_frames")
        out = {k: sum(s["study"][k] for s in status) for k in keys}
        out["pids"] = [s["host"]["pid"] for s in status if s.get("host")]
        out["states"] = sorted({s["state"] for s in status})
        return out

    async def close(self) -> None:
        await asyncio.gather(*(ws.close() for ws in self._sockets), return_exceptions=True)
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*(asyncio.to_thread(self.studio.stop, sid) for sid in self.ids))


async def _find_can(ws):
    """(scene node, instance, position) of the red can, from the viewer's first frames."""
    import numpy as np

    while True:
        messages, buffers, _ = viser_wire.decode_frame(await ws.recv())
        for m in messages:
            if m.get("type") == "BatchedMeshesMessage" and m["name"].startswith("/grabbable/"):
                pos = viser_wire.batched_positions(m, buffers)
                d = np.linalg.norm(pos[:, :2] - bench_live.CAN_XY, axis=1)
                if d.min() < 0.01:
                    return m["name"], int(d.argmin()), pos[int(d.argmin())].copy()


async def _teach(ws, node: str, index: int, can) -> None:
    """Hold the can and move it round a circle above where it stood, until the socket closes."""
    import numpy as np
    from websockets.exceptions import ConnectionClosed

    centre, k = can + np.array([-0.04, 0.0, 0.04]), 0
    try:
        await ws.send(viser_wire.drag_message("start", node, index, can, can))
        while True:
            phase = 2 * np.pi * k / (2 * TEACH_HZ)  # once round every 2 s
            target = centre + 0.04 * np.array([np.cos(phase), np.sin(phase), 0.0])
            await ws.send(viser_wire.drag_message("update", node, index, can, target))
            k += 1
            await asyncio.sleep(1.0 / TEACH_HZ)
    except ConnectionClosed:
        pass


async def health_poller(base: str, stop: asyncio.Event, every: float = 0.02) -> list[float]:
    import httpx

    times = []
    async with httpx.AsyncClient(base_url=base, timeout=10) as client:
        while not stop.is_set():
            t0 = time.perf_counter()
            r = await client.get("/api/health")
            times.append((time.perf_counter() - t0) * 1e3)
            assert r.status_code == 200, r.text
            await asyncio.sleep(every)
    return times


async def flooder(studio: Studio, sid: str, token: str, stop: asyncio.Event) -> int:
    """Floods of FLOOD drags, on the inputs websocket and the relayed viewer in turn, until `stop`; drags sent."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    sent, k = 0, 0
    drag = json.dumps({"kind": "drag", "target": [0.4, 0.1, 0.9]})
    viser_drag = viser_wire.drag_message("update", "/grabbable/sphere", 0, (0.4, 0.1, 0.9), (0.4, 0.2, 0.9))
    while not stop.is_set():
        began = time.monotonic()
        inputs = k % 2 == 0
        url = f"/api/sessions/{sid}/inputs/ws?token={token}" if inputs else f"/s/{sid}/ws?token={token}"
        options = {} if inputs else {"subprotocols": [viser_wire.SUBPROTOCOL]}
        try:
            async with connect(studio.ws(url), max_size=None, **options) as ws:
                for _ in range(FLOOD):
                    await ws.send(drag if inputs else viser_drag)
                    sent += 1
                async for _ in ws:  # the answers, until the studio closes it (over its rate)
                    if stop.is_set():
                        break
        except (ConnectionClosed, OSError):
            pass
        k += 1
        await asyncio.sleep(max(0.0, began + FLOOD_EVERY - time.monotonic()))
    return sent


async def window(studio: Studio, sessions: Sessions, seconds: float, flood: bool = False) -> dict:
    stop = asyncio.Event()
    poll = asyncio.create_task(health_poller(studio.base, stop))
    floods = asyncio.create_task(flooder(studio, sessions.ids[0], sessions.tokens[0], stop)) if flood else None
    await asyncio.sleep(0.5)  # the flood under way
    skip = 1 if flood else 0
    before, cpu0, got0 = await sessions.counts(skip), tree_cpu_s(studio.proc.pid), sessions.received
    t0 = time.perf_counter()
    await asyncio.sleep(seconds)
    after, cpu1, wall = await sessions.counts(skip), tree_cpu_s(studio.proc.pid), time.perf_counter() - t0
    got = sessions.received - got0
    stop.set()
    health = await poll
    drags = await floods if floods is not None else 0
    n = len(sessions.ids)
    d = {k: after[k] - before[k] for k in ("ticks", "late_ticks", "frames", "late_frames")}
    return {
        "sessions": n, **d, "states": after["states"], "flood_drags": drags,
        "late_frame_pct": 100 * d["late_frames"] / max(d["frames"], 1),
        "late_step_pct": 100 * d["late_ticks"] / max(d["ticks"], 1),
        "real_time": d["ticks"] * 0.01 / ((n - skip) * wall),
        "cores": sum(cpu1[p] - cpu0.get(p, 0.0) for p in cpu1) / wall,
        "client_frames_s": got / (n * wall),
        "health": (statistics.median(health), bench_live.pct(health, 99), max(health)),
        "load": os.getloadavg()[0],
    }  # fmt: skip


HEADER = (
    "| sessions | late frames | late steps | sim s per wall s | studio CPU [cores] | per session | "
    "client frames/s | /api/health p50 / p99 / max [ms] | load avg |\n|---|---|---|---|---|---|---|---|---|"
)


def line(r: dict, label: str = "") -> str:
    h = r["health"]
    return (
        f"| {r['sessions']}{label} | {r['late_frames']} of {r['frames']} ({r['late_frame_pct']:.2f} %) "
        f"| {r['late_ticks']} of {r['ticks']} ({r['late_step_pct']:.2f} %) | {r['real_time']:.3f} | {r['cores']:.2f} "
        f"| {r['cores'] / r['sessions']:.3f} | {r['client_frames_s']:.1f} | {h[0]:.1f} / {h[1]:.1f} / {h[2]:.1f} "
        f"| {r['load']:.1f} |"
    )


async def capacity(studio: Studio, n: int, seconds: float, warmup: float, teach: bool) -> None:
    sessions = Sessions(studio, teach)
    try:
        await sessions.add(1)
        await asyncio.sleep(warmup)
        base = await window(studio, sessions, seconds)
        await sessions.add(n - 1)
        await asyncio.sleep(warmup)
        full = await window(studio, sessions, seconds)
        flooded = await window(studio, sessions, seconds, flood=True)
    finally:
        await sessions.close()
    print(f"\n{PROTOCOL} sessions, {seconds:g} s each (cores: {len(os.sched_getaffinity(0))})\n\n{HEADER}")
    print(line(base, " (baseline)"))
    print(line(full))
    print(line(flooded, f", one flooded ({flooded['flood_drags']} drags)"))
    per, p99 = full["cores"] / full["sessions"] / base["cores"], base["health"][1]
    print(
        f"\nagainst the baseline: CPU per session x{per:.2f}; /api/health p99 x{full['health'][1] / p99:.2f}"
        f" ({flooded['health'][1] / p99:.2f} flooded); states {full['states']}"
    )


async def ramp(studio, seconds: float, warmup: float, start: int, step: int, most: int, teach: bool) -> tuple:
    """Sessions added `step` at a time from `start`: the largest count under LATE late frames, and the rows."""
    sessions, rows, best = Sessions(studio, teach), [], 0
    try:
        n = start
        await sessions.add(n)
        while True:
            await asyncio.sleep(warmup)
            r = await window(studio, sessions, seconds)
            rows.append(r)
            print(line(r), flush=True)
            if r["late_frame_pct"] >= 100 * LATE or r["real_time"] < 0.98 or n + step > most:
                break
            best = n
            await sessions.add(step)
            n += step
    finally:
        await sessions.close()
    return best, rows


async def soak(studio: Studio, n: int, seconds: float, every: float, warmup: float, teach: bool) -> None:
    sessions = Sessions(studio, teach)
    samples = []
    try:
        await sessions.add(n)
        await asyncio.sleep(warmup)
        print(f"\nsoak: {n} {PROTOCOL} sessions, a row every {every:g} s\n\n{HEADER}")
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            r = await window(studio, sessions, min(every, max(1.0, t_end - time.monotonic())))
            pids = (await sessions.counts())["pids"]
            r["app_mb"], r["hosts_mb"] = rss_mb(studio.proc.pid), sum(rss_mb(p) for p in pids)
            samples.append(r)
            print(line(r, f" @{len(samples) * every:.0f} s, app {r['app_mb']:.0f} MB, hosts {r['hosts_mb']:.0f} MB"))
    finally:
        await sessions.close()
    first, last = samples[0], samples[-1]
    third = max(1, len(samples) // 3)

    def late(rows) -> float:
        return 100 * sum(r["late_frames"] for r in rows) / max(1, sum(r["frames"] for r in rows))

    print(
        f"\nsoak of {n} sessions, {seconds:g} s: app memory {first['app_mb']:.0f} -> {last['app_mb']:.0f} MB "
        f"({100 * (last['app_mb'] / first['app_mb'] - 1):+.1f} %), hosts {first['hosts_mb']:.0f} -> "
        f"{last['hosts_mb']:.0f} MB ({100 * (last['hosts_mb'] / first['hosts_mb'] - 1):+.1f} %); late frames "
        f"first third {late(samples[:third]):.2f} %, last third {late(samples[-third:]):.2f} %"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=15.0, help="seconds measured per row")
    parser.add_argument("--warmup", type=float, default=5.0, help="seconds after sessions are added")
    parser.add_argument("--cpus", help="pin the studio to these cores (taskset -c)")
    parser.add_argument("--scaling", action="store_true", help="the largest count on 1 core and on 2")
    parser.add_argument("--soak", type=float, help="run --sessions for this many seconds")
    parser.add_argument("--every", type=float, default=30.0, help="seconds between soak samples")
    parser.add_argument("--teach", action="store_true", help="every client moves its red can (a moving scene)")
    parser.add_argument("--serve", nargs=2, metavar=("PORT", "DATA"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(int(args.serve[0]), Path(args.serve[1]))
        return 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        bench_live.write_protocols(data / "protocols")
        if args.scaling:
            best = {}
            for cpus, start in (("0", 2), ("0,1", 6)):
                print(f"\nstudio on cores {cpus} (taskset -c {cpus}), {args.seconds:g} s a row\n\n{HEADER}")
                with Studio(data, cpus) as studio:
                    best[cpus], _ = asyncio.run(ramp(studio, args.seconds, args.warmup, start, 2, 40, args.teach))
            ratio = best["0,1"] / max(best["0"], 1)
            print(f"\nlargest under 1 % late frames (0: not the first row): 1 core {best['0']}, 2 cores {best['0,1']}")
            print(f"2 cores against 1: x{ratio:.2f}")
        else:
            with Studio(data, args.cpus) as studio:
                if args.soak:
                    asyncio.run(soak(studio, args.sessions, args.soak, args.every, args.warmup, args.teach))
                else:
                    asyncio.run(capacity(studio, args.sessions, args.seconds, args.warmup, args.teach))
    print(f"benchmark wall time: {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
