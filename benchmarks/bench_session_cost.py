"""The CPU one live study session costs, the figure the default `max_live_sessions` is computed from.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_session_cost.py [--seconds S] [--counts 1,4]
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_session_cost.py --profile [--seconds S]

The studio runs as under `dyad serve` in a child process (`bench_latency`'s, so with the studio's default
session hosts). For each count, that many `pick_and_place` study sessions (cognitive-map learner,
cameras, MCAP recording and database on), started, each with one relayed viewer client reading every
frame; after a 2 s warm-up, the CPU time of the studio's whole process tree (the app and its session
hosts, user + system, from /proc) per wall second over S seconds. The cost of a session is the slope
between the smallest and largest count (what one more session adds, the app's own share apart), in
cores; `server.settings.default_max_live_sessions` gives floor(cores × CPU_HEADROOM / cost).

`--profile`: one such session, its host's CPU by piece of the control step and by thread over S seconds
(`benchmarks/host_profile/sitecustomize.py`, on the studio's PYTHONPATH, wraps the pieces in the host).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_latency  # noqa: E402  (the studio child)
import bench_live  # noqa: E402
import viser_wire  # noqa: E402  (viser's camera message)


def tree_cpu_s(root: int) -> dict[int, float]:
    """CPU seconds (user + system) of `root` and each of its descendants, by pid."""
    parents, cpu = {}, {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(entry)] = int(fields[1])
        cpu[int(entry)] = (int(fields[11]) + int(fields[12])) / tick
    tree, grew = {root}, True
    while grew:
        more = {p for p, pp in parents.items() if pp in tree} - tree
        tree |= more
        grew = bool(more)
    return {p: cpu[p] for p in tree if p in cpu}


async def row(studio, n: int, seconds: float) -> dict:
    from websockets.asyncio.client import connect

    sessions = [studio.create("pick_and_place") for _ in range(n)]
    sockets, tasks = [], []
    try:
        for s in sessions:
            url = studio.ws(f"/s/{s['id']}/ws?token={s['participant_token']}")
            ws = await connect(url, subprotocols=[viser_wire.SUBPROTOCOL], max_size=None)
            await ws.send(viser_wire.camera_message())
            sockets.append(ws)

            async def read(ws=ws) -> None:
                async for _ in ws:
                    pass

            tasks.append(asyncio.create_task(read()))
        await asyncio.sleep(2.0)  # warm-up
        before, t0 = tree_cpu_s(studio.proc.pid), time.perf_counter()
        steps0 = [studio.status(s["id"])["steps"] for s in sessions]
        await asyncio.sleep(seconds)
        after, wall = tree_cpu_s(studio.proc.pid), time.perf_counter() - t0
        status = [studio.status(s["id"]) for s in sessions]
    finally:
        await asyncio.gather(*(ws.close() for ws in sockets), return_exceptions=True)
        for t in tasks:
            t.cancel()
        for s in sessions:
            studio.stop(s["id"])
    cpu = sum(after[p] - before.get(p, 0.0) for p in after)
    steps = sum(s["steps"] - s0 for s, s0 in zip(status, steps0, strict=True))
    late = sum(s["late_steps"] for s in status)
    return {"sessions": n, "cores": cpu / wall, "real_time": steps * 0.01 / (n * wall), "late_steps": late}


async def profile(studio, seconds: float, out: Path) -> None:
    import json

    from websockets.asyncio.client import connect

    s = studio.create("pick_and_place")
    url = studio.ws(f"/s/{s['id']}/ws?token={s['participant_token']}")
    async with connect(url, subprotocols=[viser_wire.SUBPROTOCOL], max_size=None) as ws:
        await ws.send(viser_wire.camera_message())
        reader = asyncio.create_task(_drain(ws))
        await asyncio.sleep(3.0)  # warm-up, and a first report written
        path = out / f"{studio.status(s['id'])['host']['pid']}.json"
        a, st0 = json.loads(path.read_text()), studio.status(s["id"])
        await asyncio.sleep(seconds)
        b, st1 = json.loads(path.read_text()), studio.status(s["id"])
        await ws.close()
        reader.cancel()
    studio.stop(s["id"])
    wall = b["t"] - a["t"]
    print(f"\none pick_and_place host, {wall:.1f} s, load average {os.getloadavg()[0]:.1f}")
    steps = st1["steps"] - st0["steps"]
    print(f"host CPU {(b['cpu'] - a['cpu']) / wall:.3f} cores; {steps} steps; frames {st1['frames']}\n")
    print("| piece | calls/s | CPU [ms/s] | CPU a call [us] |\n|---|---|---|---|")
    for label, (n, cpu) in b["pieces"].items():
        n0, cpu0 = a["pieces"].get(label, (0, 0.0))
        calls, used = (n - n0) / wall, (cpu - cpu0) / wall
        print(f"| {label} | {calls:.1f} | {1e3 * used:.1f} | {1e6 * used / max(calls, 1e-9):.0f} |")
    print("\n| thread | CPU [cores] |\n|---|---|")
    for name, cpu in b["threads"].items():
        print(f"| {name} | {(cpu - a['threads'].get(name, 0.0)) / wall:.3f} |")


async def _drain(ws) -> None:
    async for _ in ws:
        pass


def main() -> int:
    from server.settings import CPU_HEADROOM, Settings, default_max_live_sessions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="seconds measured per count")
    parser.add_argument("--counts", default="1,4", help="session counts, comma-separated")
    parser.add_argument("--profile", action="store_true", help="one session's host CPU by piece and thread")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        bench_live.write_protocols(data / "protocols")
        if args.profile:
            (data / "profile").mkdir()
            here = str(Path(__file__).resolve().parent / "host_profile")
            os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))
            os.environ["DYAD_HOST_PROFILE"] = str(data / "profile")
            with bench_latency.Studio(data) as studio:
                asyncio.run(profile(studio, args.seconds, data / "profile"))
            return 0
        with bench_latency.Studio(data) as studio:
            rows = [asyncio.run(row(studio, n, args.seconds)) for n in counts]
    print(f"\nsession hosts: {Settings().session_hosts}; cores: {len(os.sched_getaffinity(0))}\n")
    print("| sessions | studio CPU [cores] | sim s per wall s | late steps (whole run) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['sessions']} | {r['cores']:.3f} | {r['real_time']:.3f} | {r['late_steps']} |")
    lo, hi = rows[0], rows[-1]
    cost = (hi["cores"] - lo["cores"]) / max(hi["sessions"] - lo["sessions"], 1) if len(rows) > 1 else lo["cores"]
    print(f"\ncost of a session: {cost:.3f} cores (app and first session: {lo['cores']:.3f})")
    cpus = len(os.sched_getaffinity(0))
    print(f"floor({cpus} x {CPU_HEADROOM} / {cost:.3f}) = {int(cpus * CPU_HEADROOM / cost)} sessions; ", end="")
    print(f"the studio's default now: {default_max_live_sessions()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
