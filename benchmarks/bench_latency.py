"""Input → scene-update latency through the app's relay, beside viser's direct websocket, in one run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_latency.py [--samples N]

The studio runs as under `dyad serve` (uvicorn, one worker) in a child process on 127.0.0.1 with a study
session of `bench_live.py`'s hold protocol (Katana, an arm that holds still, recording and database on).
One client in this process holds the red can and, each sample, once the can hangs at rest plus a random
0–40 ms, moves the target 8 cm, then times the first scene-update frame in which the can has moved
≥ 1 mm towards it (`bench_live.latency`). Three paths, each a fresh session:

- relay, viser drag: the browser's own path (app relay → viser → async callback → input queue), the
  frames read on the relayed websocket;
- relay, inputs websocket: a JSON drag on `/api/sessions/{id}/inputs/ws`, frames on the relayed websocket;
- viser direct: the same drag straight to the session's viser port with its viewer key (the baseline the
  relay adds to; the benchmark's child serves the key on a route of its own, which the studio has not).
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_live  # noqa: E402  (the studio child, viser's wire format and the latency sampler)

PATHS = ("relay, viser drag", "relay, inputs websocket", "viser direct")


def serve(port: int, data: Path) -> None:
    """bench_live's studio, plus a token-checked route giving a session's viewer port and key (benchmark only)."""
    import uvicorn
    from fastapi import Depends

    from server.app import create_app
    from server.deps import experimenter
    from server.serve import uvicorn_config
    from server.settings import Settings

    settings = Settings(
        experimenter_token=bench_live.TOKEN, data_dir=data, protocol_dir=data / "protocols", port=port,
        viser_port_start=8800, max_live_sessions=16,
    )  # fmt: skip
    app = create_app(settings)

    @app.get("/bench/viewer/{sid}", dependencies=[Depends(experimenter)])
    def viewer_of(sid: str) -> dict:
        live = app.state.registry.get(sid).live
        return {"port": live.viewer_port, "key": live.viewer_key}

    uvicorn.Server(uvicorn_config(app, settings, log_level="warning")).run()


class Studio(bench_live.Studio):
    def __init__(self, data: Path):  # bench_live's studio, its child this file's (which serves the viewer key)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--serve", str(self.port), str(data)],
            stdout=subprocess.DEVNULL,
            cwd=Path(__file__).resolve().parent.parent,
        )

    def viewer(self, sid: str) -> dict:
        import httpx

        return httpx.get(f"{self.base}/bench/viewer/{sid}", headers=bench_live.EXP, timeout=10).json()


async def sample(studio: Studio, samples: int, path: str) -> dict:
    """bench_live.latency over one path; the direct one connects to the viser port with the key."""
    if path == "viser direct":
        from server.viewer.viewer_key import key_headers

        original_ws, original_create = studio.ws, studio.create
        holder: dict = {}

        def create(protocol: str) -> dict:
            created = original_create(protocol)
            holder.update(studio.viewer(created["id"]), sid=created["id"])
            return created

        def ws(route: str) -> str:
            if route.startswith(f"/s/{holder['sid']}/ws"):
                return f"ws://127.0.0.1:{holder['port']}"
            return original_ws(route)

        from websockets.asyncio import client

        original_connect = client.connect

        def connect(url, **kwargs):
            if url.startswith("ws://127.0.0.1:") and "/" not in url[len("ws://127.0.0.1:") :]:
                kwargs["additional_headers"] = key_headers(holder["key"])
            return original_connect(url, **kwargs)

        studio.create, studio.ws, client.connect = create, ws, connect
        try:
            result = await bench_live.latency(studio, samples, "viser drag")
        finally:
            studio.create, studio.ws, client.connect = original_create, original_ws, original_connect
    else:
        result = await bench_live.latency(studio, samples, path.removeprefix("relay, "))
    result["via"] = path
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=60, help="latency samples per path")
    parser.add_argument("--serve", nargs=2, metavar=("PORT", "DATA"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(int(args.serve[0]), Path(args.serve[1]))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        bench_live.write_protocols(data / "protocols")
        with Studio(data) as studio:
            results = [asyncio.run(sample(studio, args.samples, path)) for path in PATHS]
    print("\ninput → scene-update latency [ms]\n")
    print("| path | samples | p50 | p99 | max | until viser sent, p50 | viser → client, p50 |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        total = [row[0] for row in r["rows"]]
        if not total:
            print(f"| {r['via']} | 0 (missed {r['missed']}) | | | | | |")
            continue
        print(
            f"| {r['via']} | {len(total)} (missed {r['missed']}) | {bench_live.pct(total, 50):.1f} "
            f"| {bench_live.pct(total, 99):.1f} | {max(total):.1f} "
            f"| {statistics.median(row[1] for row in r['rows']):.1f} "
            f"| {statistics.median(row[2] for row in r['rows']):.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
