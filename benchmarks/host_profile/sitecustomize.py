"""Per-piece CPU of a session host (`bench_session_cost.py --profile`): imported by every interpreter that
has this folder on PYTHONPATH; in a session host (a "spawn" child) with DYAD_HOST_PROFILE set, it wraps the
pieces of a control step and adds up the CPU time (`time.thread_time`, the calling thread's) and calls of
each, and writes them with every thread's CPU time to DYAD_HOST_PROFILE/<pid>.json once a second.
"""

from __future__ import annotations

import os
import sys

PIECES = (  # (module, class, method, label)
    ("sim.world", "World", "step", "world.step (physics, sensors, cameras)"),
    ("sim.world", "World", "_observe", "  world._observe (sensors, cameras)"),
    ("sim.cameras", "CameraRig", "render", "    camera render"),
    ("learning.cognitive_map.learner", "CognitiveMapLearner", "act", "learner.act"),
    ("learning.cognitive_map.learner", "CognitiveMapLearner", "update", "learner.update"),
    ("studies.run.session_log", "SessionLog", "tick", "recording (SessionLog.tick)"),
    ("server.live.session", "LiveSession", "_on_tick", "live session's on_tick"),
    ("server.live.session", "LiveSession", "_publish", "  a frame (LiveSession._publish)"),
    ("server.viewer.scene_viewer", "SceneViewer", "publish", "    SceneViewer.publish"),
    ("server.hosts.host_process", "_HostLoop", "snapshot", "snapshot (status, poses)"),
    ("multiprocessing.connection", "Connection", "send", "pipe send (pickling)"),
)


def _install(out: str) -> None:
    import functools
    import importlib
    import json
    import threading
    import time

    totals: dict[str, list[float]] = {}

    def wrap(cls, name: str, label: str) -> None:
        original = getattr(cls, name)

        @functools.wraps(original)
        def timed(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                entry = totals.setdefault(label, [0, 0.0])
                entry[0] += 1
                entry[1] += time.thread_time() - t0

        setattr(cls, name, timed)

    for module, cls, method, label in PIECES:
        wrap(getattr(importlib.import_module(module), cls), method, label)

    def dump() -> None:
        tick = os.sysconf("SC_CLK_TCK")
        names = {str(t.native_id): t.name for t in threading.enumerate()}
        threads = {}
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            threads[names.get(tid, f"native {tid}")] = (int(fields[11]) + int(fields[12])) / tick
        report = {"t": time.monotonic(), "cpu": sum(os.times()[:2]), "threads": threads, "pieces": totals}
        with open(f"{out}/{os.getpid()}.json.tmp", "w") as f:
            json.dump(report, f)
        os.replace(f"{out}/{os.getpid()}.json.tmp", f"{out}/{os.getpid()}.json")

    def dumper() -> None:
        while True:
            time.sleep(1.0)
            dump()

    threading.Thread(target=dumper, name="host-profile", daemon=True).start()


if os.environ.get("DYAD_HOST_PROFILE") and "--multiprocessing-fork" in sys.argv:
    _install(os.environ["DYAD_HOST_PROFILE"])
