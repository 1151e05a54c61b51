"""Camera renders with llvmpipe's worker threads (its default: one a CPU) against none (`LP_NUM_THREADS=0`,
what `sim.gl.use_egl` sets unless told otherwise), per scenario and image size.

    python benchmarks/bench_render_threads.py [--frames 600]

Mesa reads LP_NUM_THREADS once, when it loads, so each variant renders in a process of its own; the
variants alternate, three rounds each, and the table gives the median CPU and wall time a frame (all of a
scenario's cameras) and the ratio to the default's. The images are hashed: a variant that drew something
else would show another hash (the two must be the same, bit for bit).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = (("dexter_gestures", 160, 120), ("katana_pick_place", 160, 120), ("katana_pick_place", 640, 480))

CHILD = """
import hashlib, json, resource, sys, time
sys.path.insert(0, {root!r})
from sim.gl import use_egl
use_egl()
import mujoco
from sim.world import World, WorldConfig
scenario, width, height, frames = {scenario!r}, {width}, {height}, {frames}
world = World(WorldConfig(image_width=width, image_height=height))
world.reset(scenario, 0)
mujoco.mj_forward(world.model, world.data)
first = world.rig.render(world.data)
digest = hashlib.sha1(b"".join(first[c].tobytes() for c in sorted(first))).hexdigest()[:12]
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
for _ in range(frames):
    world.rig.render(world.data)
r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
cpu = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
print(json.dumps({{"cpu_ms": cpu / frames * 1e3, "wall_ms": (t1 - t0) / frames * 1e3, "images": digest}}))
"""


def _run(scenario: str, width: int, height: int, frames: int, threads: str) -> dict:
    env = {**os.environ, "LP_NUM_THREADS": threads, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    code = CHILD.format(root=str(ROOT), scenario=scenario, width=width, height=height, frames=frames)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    default = str(os.cpu_count() or 1)  # llvmpipe's own default
    variants = {f"llvmpipe default ({default} threads)": default, "LP_NUM_THREADS=0 (ours)": "0"}
    print(f"{args.frames} frames a run, {args.rounds} rounds, {os.cpu_count()} CPUs")
    print(f"{'scenario':18s} {'size':8s} {'variant':30s} {'CPU ms':>7s} {'wall ms':>8s} {'CPU ratio':>9s}  images")
    for scenario, w, h in CASES:
        runs: dict[str, list[dict]] = {name: [] for name in variants}
        for _ in range(args.rounds):
            for name, threads in variants.items():
                runs[name].append(_run(scenario, w, h, args.frames, threads))
        base = statistics.median(r["cpu_ms"] for r in runs[next(iter(variants))])
        for name, rs in runs.items():
            cpu, wall = statistics.median(r["cpu_ms"] for r in rs), statistics.median(r["wall_ms"] for r in rs)
            images = ",".join(sorted({r["images"] for r in rs}))
            print(f"{scenario:18s} {w}x{h:<5d} {name:30s} {cpu:7.2f} {wall:8.2f} {cpu / base:9.2f}  {images}")


if __name__ == "__main__":
    main()
