"""A seed sweep on Ray against the same seeds run one after another, in the same run: speed-up and Ray's
overhead per seed; the local process pool beside them.

    python benchmarks/bench_sweep.py [--seeds 10] [--cpus 2] [--protocol demo]

One after another: `run_protocol` of each seed in this process (after one untimed seed, so imports and
the first model compile are not counted against it). Ray: a local Ray of `--cpus` CPUs started here
(its start timed apart), then `run_sweep(engine="ray")` of the same seeds, each a task shipping its folder
back. Local: `run_sweep(engine="local", jobs=--cpus)`. Overhead per seed is what a seed costs on the
engine beyond its run alone: (cpus × sweep wall − Σ one-after-another walls) / seeds, in core-seconds.

On a shared machine the walls follow the other jobs' load; the CPU time each way took does not, nearly:
this process's and its descendants' (Ray's GCS, raylet and workers, the pool's processes), read from
/proc every 0.2 s (Linux). From it, the CPU per seed, Ray's CPU overhead per seed, and the speed-up the
engine could give at most on `--cpus` idle cores (one-after-another CPU / (engine CPU / cpus)).
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import threading
import time
from pathlib import Path

from sim.gl import use_egl

use_egl()  # before anything imports MuJoCo

from studies.run.runner import run_protocol  # noqa: E402
from studies.run.sweep import run_sweep  # noqa: E402


class CpuMeter:
    """CPU seconds of this process and every descendant seen while it is on (Linux /proc)."""

    TICK = os.sysconf("SC_CLK_TCK")

    def __enter__(self) -> CpuMeter:
        self.seen: dict[int, float] = {}
        self.before = self._all()
        self.own = time.process_time()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join()
        self._record(self._all())
        own = time.process_time() - self.own
        self.seconds = own + sum(v - self.before.get(pid, 0.0) for pid, v in self.seen.items())

    def _sample(self) -> None:
        while not self._stop.wait(0.2):
            self._record(self._all())

    def _record(self, now: dict[int, float]) -> None:
        for pid, v in now.items():
            self.seen[pid] = max(v, self.seen.get(pid, 0.0))

    def _all(self) -> dict[int, float]:
        """Descendants' user + system CPU [s], by pid."""
        stats = {}
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                stats[int(entry.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / self.TICK)
        children: dict[int, list[int]] = {}
        for pid, (ppid, _) in stats.items():
            children.setdefault(ppid, []).append(pid)
        out, todo = {}, list(children.get(os.getpid(), []))
        while todo:
            pid = todo.pop()
            out[pid] = stats[pid][1]
            todo.extend(children.get(pid, []))
        return out


def one_after_another(protocol: str, seeds: list[int], root: Path) -> list[float]:
    walls = []
    for seed in seeds:
        t = time.perf_counter()
        run_protocol(protocol, seed, root / f"seed-{seed}", progress=False)
        walls.append(time.perf_counter() - t)
    return walls


def on_ray(protocol: str, seeds: list[int], root: Path, cpus: int) -> tuple[float, float, list[float]]:
    import ray

    t = time.perf_counter()
    ray.init(num_cpus=cpus, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    started = time.perf_counter() - t
    try:
        t = time.perf_counter()
        sweep = run_sweep(protocol, seeds, root, engine="ray", progress=False)
        wall = time.perf_counter() - t
    finally:
        ray.shutdown()
    return started, wall, [s["wall_s"] for s in sweep["seeds"]]


def on_local(protocol: str, seeds: list[int], root: Path, cpus: int) -> tuple[float, list[float]]:
    t = time.perf_counter()
    sweep = run_sweep(protocol, seeds, root, engine="local", jobs=cpus, progress=False)
    return time.perf_counter() - t, [s["wall_s"] for s in sweep["seeds"]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--cpus", type=int, default=2)
    parser.add_argument("--protocol", default="demo")
    args = parser.parse_args()
    seeds = list(range(args.seeds))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        run_protocol(args.protocol, 10_000, root / "warm-up", progress=False)
        with CpuMeter() as seq_cpu:
            seq = one_after_another(args.protocol, seeds, root / "sequential")
        with CpuMeter() as ray_cpu:
            ray_start, ray_wall, ray_tasks = on_ray(args.protocol, seeds, root / "ray", args.cpus)
        with CpuMeter() as local_cpu:
            local_wall, local_tasks = on_local(args.protocol, seeds, root / "local", args.cpus)
    total = sum(seq)
    n, cpus = len(seeds), args.cpus
    load = os.getloadavg()[0]
    print(f"{args.protocol}, {n} seeds, {cpus} CPUs, {os.cpu_count()} cores here, load average {load:.1f} at the end")
    print(f"one seed alone: mean {total / n:.2f} s (min {min(seq):.2f}, max {max(seq):.2f})")
    print("| engine | wall [s] | speed-up | mean seed wall inside [s] | overhead per seed [core-s] |")
    print("|---|---|---|---|---|")
    print(f"| one after another | {total:.1f} | 1.00 | {total / n:.2f} | 0 |")
    for name, wall, inside in (
        (f"ray ({cpus} CPUs), sweep", ray_wall, ray_tasks),
        (f"ray ({cpus} CPUs), with its start ({ray_start:.1f} s)", ray_start + ray_wall, ray_tasks),
        (f"local pool ({cpus} processes)", local_wall, local_tasks),
    ):
        overhead = (cpus * wall - total) / n
        print(f"| {name} | {wall:.1f} | {total / wall:.2f} | {sum(inside) / n:.2f} | {overhead:.2f} |")
    print()
    print("| engine | CPU [s] | CPU per seed [s] | CPU overhead per seed [s] | speed-up at most, idle cores |")
    print("|---|---|---|---|---|")
    for name, meter in (
        ("one after another", seq_cpu),
        (f"ray ({cpus} CPUs), its start included", ray_cpu),
        (f"local pool ({cpus} processes)", local_cpu),
    ):
        extra = (meter.seconds - seq_cpu.seconds) / n
        ideal = seq_cpu.seconds / (meter.seconds / cpus) if meter is not seq_cpu else 1.0  # an upper bound
        print(f"| {name} | {meter.seconds:.1f} | {meter.seconds / n:.2f} | {extra:.2f} | {ideal:.2f} |")


if __name__ == "__main__":
    main()
