"""CPU seconds of a whole protocol run against its floor: the physics and the camera renders it needs.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_protocol_cpu.py gaze [--seed 0] [--participants N]

The protocol runs as `dyad run` runs it (studies.run.runner.run_protocol: recording, database, summary)
in a child process; its CPU time (user + system) is the parent's `getrusage(RUSAGE_CHILDREN)`. In the
same run the child times, with `time.process_time`, every physics call of the world (`mj_step`, and
`mj_step1`/`mj_step2` around a grab) and every camera render (`CameraRig.render`: the frames someone
reads). The floor is their sum: what any implementation of the same protocol, stepping the same model
and rendering the same frames, must spend; the ratio says how much the rest of the run (learner,
perception, simulated people, recording) adds on top of it. Prints one JSON line and a short table.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # runnable as `python benchmarks/...`


class _Timed:
    """A stand-in for the `mujoco` module inside sim.world: its physics calls timed and counted."""

    PHYSICS = ("mj_step", "mj_step1", "mj_step2")

    def __init__(self, module):
        self._module, self.seconds, self.calls, self.steps = module, 0.0, 0, 0
        for name in self.PHYSICS:
            setattr(self, name, self._timed(getattr(module, name), name))

    def _timed(self, fn, name):
        def call(*args, **kwargs):
            t = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.process_time() - t
                self.calls += 1
                if name != "mj_step2":  # a grab's substep is mj_step1 + mj_step2: counted once
                    self.steps += kwargs.get("nstep", 1)

        return call

    def __getattr__(self, name):
        return getattr(self._module, name)


# --parts: CPU seconds inside these methods (a call inside another of its part counted once). The learner
# and the people only step no physics and render nothing (the world does); the learner's part holds seed
# 001's perception, timed on its own as well.
PARTS = {
    "learner_s": [("learning.gestures.learner", "GestureLearner", ("begin_episode", "act", "end_episode")),
                  ("learning.control_basis.learner", "ControlBasisLearner", ("begin_episode", "act", "end_episode"))],
    "of_which_perception_001_s": [("learning.control_basis.perception", "Perception", ("perceive",))],
    "recording_s": [("studies.run.session_log", "SessionLog", ("scene", "tick", "inputs", "decision", "event"))],
    "people_s": [("studies.participants.gesture_participants", "GestureParticipant", ("poll",)),
                 ("studies.participants.gesture_participants", "NaivePerson", ("poll",)),
                 ("studies.participants.helper", "Helper", ("poll",)),
                 ("studies.participants.dexter_teacher", "DexterTeacher", ("poll",))],
}  # fmt: skip


def _time_parts() -> dict[str, float]:
    import importlib

    seconds = dict.fromkeys(PARTS, 0.0)
    for part, targets in PARTS.items():
        depth = [0]
        for module, cls, methods in targets:
            try:
                owner = getattr(importlib.import_module(module), cls)
            except (ImportError, AttributeError):
                continue
            for name in methods:
                setattr(owner, name, _timed_method(getattr(owner, name), part, seconds, depth))
    return seconds


def _timed_method(fn, part: str, seconds: dict[str, float], depth: list[int]):
    def call(*args, **kwargs):
        if depth[0]:
            return fn(*args, **kwargs)
        depth[0] += 1
        t = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[part] += time.process_time() - t
            depth[0] -= 1

    return call


def child(protocol: str, seed: int, participants: int | None, out: str, parts: bool = False) -> dict:
    from sim.gl import use_egl

    use_egl()
    import sim.cameras
    import sim.world
    from studies.run.runner import run_protocol

    physics = _Timed(sim.world.mujoco)
    sim.world.mujoco = physics
    renders = {"seconds": 0.0, "frames": 0}
    render = sim.cameras.CameraRig.render

    def timed_render(self, data):
        t = time.process_time()
        try:
            return render(self, data)
        finally:
            renders["seconds"] += time.process_time() - t
            renders["frames"] += len(self.cameras)

    sim.cameras.CameraRig.render = timed_render
    timed_parts = _time_parts() if parts else {}
    t = time.process_time()
    run_protocol(protocol, seed, out, participants=participants, progress=False)
    return {
        **{k: round(v, 2) for k, v in timed_parts.items()},
        "run_cpu_s_in_child": round(time.process_time() - t, 2),
        "physics_s": round(physics.seconds, 2),
        "physics_substeps": physics.steps,
        "render_s": round(renders["seconds"], 2),
        "camera_frames": renders["frames"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("protocol")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--participants", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="keep the run here (default: a temporary folder)")
    parser.add_argument(
        "--parts", action="store_true", help="also time the learner, seed 001's perception, recording, people"
    )
    parser.add_argument("--child", metavar="OUT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.protocol, args.seed, args.participants, args.child, args.parts)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = str(args.out or tmp)
        cmd = [sys.executable, __file__, args.protocol, "--seed", str(args.seed), "--child", out]
        if args.participants is not None:
            cmd += ["--participants", str(args.participants)]
        if args.parts:
            cmd.append("--parts")
        before, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}  # this checkout's code, wherever run from
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter() - wall
        if done.returncode:
            sys.stderr.write(done.stderr)
            return done.returncode
        row = json.loads(done.stdout.strip().splitlines()[-1])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    floor = row["physics_s"] + row["render_s"]
    row.update(
        protocol=args.protocol,
        seed=args.seed,
        participants=args.participants,
        cpu_s=round(cpu, 2),
        wall_s=round(wall, 2),
        floor_s=round(floor, 2),
        ratio=round(cpu / floor, 2) if floor else None,
    )
    print(json.dumps(row))
    print(
        f"{args.protocol} seed {args.seed}: {cpu:.1f} s CPU ({wall:.0f} s wall); floor {floor:.1f} s = physics "
        f"{row['physics_s']:.1f} s ({row['physics_substeps']} substeps) + renders {row['render_s']:.1f} s "
        f"({row['camera_frames']} camera frames); {cpu / floor if floor else float('nan'):.2f} x the floor"
    )
    if args.parts:
        print("  " + ", ".join(f"{k.removesuffix('_s').replace('_', ' ')} {row[k]:.1f} s" for k in PARTS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
