"""Session tick cost with recording on against off (the same session, the same run), and MCAP size.

    python benchmarks/bench_session.py [--rounds N]

Each round runs one demo-protocol session (Katana, scripted learner, simulated helper) twice: with a
real SessionRecorder and with a recorder that drops everything. Cameras render at their default rate
in both, so the ratio is the recording's share of a real tick.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from sim.gl import use_egl

use_egl()  # before anything imports MuJoCo

import numpy as np  # noqa: E402

from sim.world import World, WorldConfig  # noqa: E402
from studies.participants.profiles import make_participant  # noqa: E402
from studies.protocols.protocol import load_named  # noqa: E402
from studies.protocols.schedule import compile_schedule  # noqa: E402
from studies.recording.writer import SessionRecorder  # noqa: E402
from studies.run.clock import FastClock  # noqa: E402
from studies.run.learners import make_learner  # noqa: E402
from studies.run.session import Session  # noqa: E402
from studies.run.session_log import LogRates, SessionLog  # noqa: E402


class NullRecorder:
    def __getattr__(self, name):
        return lambda *a, **k: None


def run_once(record: bool, folder: Path, protocol) -> tuple[float, int, float, int]:
    ps = compile_schedule(protocol, 0).participants[0]
    world = World(WorldConfig())
    world.reset(protocol.scenario, 0)
    path = folder / f"bench_{time.perf_counter_ns()}.mcap"
    recorder = SessionRecorder.open(path, {"format_version": 1}) if record else NullRecorder()
    log = SessionLog(recorder, world, ps.code, "scripted", LogRates())
    person = make_participant("naive", ps.code, np.random.default_rng(0))
    session = Session(
        world, make_learner(protocol, np.random.default_rng(0)), person, ps, protocol.scenario, log, FastClock(), 0
    )
    t = time.perf_counter()
    results = session.run()
    wall = time.perf_counter() - t
    recorder.close()
    ticks = sum(round(r.duration / world.config.control_dt) for r in results)
    sim_seconds = sum(r.duration for r in results)
    size = path.stat().st_size if record else 0
    world.close()
    return wall, ticks, sim_seconds, size


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    protocol = load_named("demo")
    on, off, sizes, minutes = [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        run_once(True, Path(d), protocol)  # warm-up
        for _ in range(args.rounds):
            for record in (False, True):
                wall, ticks, sim_s, size = run_once(record, Path(d), protocol)
                (on if record else off).append(wall / ticks * 1e6)
                if record:
                    sizes.append(size)
                    minutes.append(sim_s / 60)
    t_on, t_off = statistics.median(on), statistics.median(off)
    print("| recording | tick [µs] (median of rounds) |")
    print("|---|---|")
    print(f"| off | {t_off:.1f} |")
    print(f"| on  | {t_on:.1f} |")
    print(f"recording overhead: {t_on / t_off:.3f}x ({(t_on / t_off - 1) * 100:.1f} %; target under 10 %)")
    print(
        f"MCAP size: {statistics.median(s / m for s, m in zip(sizes, minutes, strict=True)) / 1e6:.2f} MB per "
        "minute of session (20 Hz transforms, 50 Hz joint states, 1 Hz 80x60 PNG, every input and decision)"
    )


if __name__ == "__main__":
    main()
