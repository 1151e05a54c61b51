"""Session hosts against in-process sessions, measured in the same run, through the real app (TestClient).

    python benchmarks/bench_hosts.py [--sessions N] [--window S] [--kills K]

For each of `session_hosts` = thread and process: N free-play sessions (katana_pick_place, started), then
over `window` seconds the steps they took against real time (100 steps/s each), their late steps, and
`GET /api/health` latency (p50, p99, max) while they run; the time to open one session. With process
hosts, also K times: kill -9 of one host while the others run, the time until the app reports it
failed, and the others' steps in the second after.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

from sim.gl import use_egl

use_egl()  # before anything imports MuJoCo

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from study_path_helpers import EXP, studio  # noqa: E402

STEPS_PER_S = 100  # control steps a real-time session takes each second


def _status(client, sid: str) -> dict:
    return client.get(f"/api/sessions/{sid}", headers=EXP).json()["status"]


def _open(client) -> tuple[str, float]:
    t0 = time.perf_counter()
    r = client.post("/api/sessions", json={"scenario": "katana_pick_place", "start": True}, headers=EXP)
    assert r.status_code == 201, r.text
    return r.json()["id"], time.perf_counter() - t0


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def run_mode(mode: str, n: int, window: float, kills: int) -> dict:
    with tempfile.TemporaryDirectory() as data, studio(Path(data), 0, session_hosts=mode, max_live_sessions=64) as c:
        opened = [_open(c) for _ in range(n)]
        sids = [sid for sid, _ in opened]
        for sid in sids:  # every one stepping before the window
            while _status(c, sid)["steps"] < 10:
                time.sleep(0.02)
        before = {sid: _status(c, sid) for sid in sids}
        t0, health = time.monotonic(), []
        while time.monotonic() - t0 < window:
            h0 = time.perf_counter()
            c.get("/api/health")
            health.append((time.perf_counter() - h0) * 1e3)
            time.sleep(0.01)
        wall = time.monotonic() - t0
        after = {sid: _status(c, sid) for sid in sids}
        steps = sum(after[s]["steps"] - before[s]["steps"] for s in sids)
        late = sum(after[s]["late_steps"] - before[s]["late_steps"] for s in sids)
        out = {
            "mode": mode,
            "sessions": n,
            "open_s_median": statistics.median(t for _, t in opened),
            "real_time_fraction": steps / (n * STEPS_PER_S * wall),
            "late_fraction": late / max(1, steps),
            "health_ms": (statistics.median(health), _pct(health, 0.99), max(health)),
        }
        if mode == "process" and kills:
            out["kills"] = [_kill_one(c, sids) for _ in range(min(kills, n - 1))]
        return out


def _kill_one(c, sids: list[str]) -> dict:
    victim = next(s for s in sids if _status(c, s)["state"] == "running")
    others = [s for s in sids if s != victim and _status(c, s)["state"] == "running"]
    pid = _status(c, victim)["host"]["pid"]
    before = {s: _status(c, s)["steps"] for s in others}
    os.kill(pid, signal.SIGKILL)
    t0 = time.monotonic()
    while _status(c, victim)["state"] != "failed":
        time.sleep(0.002)
    detected = time.monotonic() - t0
    while time.monotonic() - t0 < 1.0:
        time.sleep(0.01)
    wall = time.monotonic() - t0
    steps = [_status(c, s)["steps"] - before[s] for s in others]
    return {"failed_after_ms": detected * 1e3, "others_real_time_fraction": min(steps) / (STEPS_PER_S * wall)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--window", type=float, default=5.0)
    ap.add_argument("--kills", type=int, default=3)
    args = ap.parse_args(argv)
    for mode in ("thread", "process"):
        r = run_mode(mode, args.sessions, args.window, args.kills)
        h = r["health_ms"]
        print(
            f"{mode:7s} {r['sessions']} sessions: open {r['open_s_median']:.2f} s, "
            f"steps {100 * r['real_time_fraction']:.1f} % of real time, late {100 * r['late_fraction']:.2f} %, "
            f"/api/health p50 {h[0]:.1f} ms p99 {h[1]:.1f} ms max {h[2]:.1f} ms"
        )
        for k in r.get("kills", []):
            print(
                f"        kill -9 of one host: failed after {k['failed_after_ms']:.0f} ms; the others at "
                f"{100 * k['others_real_time_fraction']:.0f} % of real time in the second after (the slowest)"
            )


if __name__ == "__main__":
    main()
