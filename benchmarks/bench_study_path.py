"""The study path's costs against baselines measured in the same run, through the real app (TestClient).

    python benchmarks/bench_study_path.py [--consents N] [--sessions N]

- consent: `POST /study/{study}/consent` (assignment over the study's enrollments, then participant,
  consent record, enrollment and decision in one `synchronous=FULL` transaction), against
  `GET /api/health` (the app's cheapest request) and against the database alone (`Database.enroll`,
  durable, and `add_participant`, SQLite's default `synchronous=NORMAL`).
- session: `POST /study/{study}/session` (a live study session: world, learner, recorder, viewer) against
  `POST /api/sessions` for free play in the same scenario (world and viewer only).

The test protocol `tests/protocols/study_groups.toml` (twelve slots, learners not shared) is the study.
"""

from __future__ import annotations

import argparse
import os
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

from studies.protocols.protocol import load_protocol  # noqa: E402

STUDY = "study_groups"


def timed(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def line(name: str, ms: list[float], baseline: float | None = None) -> None:
    med = statistics.median(ms)
    ratio = f"  x{med / baseline:6.1f}" if baseline else ""
    print(f"  {name:<58} median {med:8.2f} ms  p90 {sorted(ms)[int(0.9 * (len(ms) - 1))]:8.2f} ms{ratio}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--consents", type=int, default=12, help="at most the study's 12 slots")
    ap.add_argument("--sessions", type=int, default=3)
    args = ap.parse_args()
    consent = load_protocol(ROOT / "tests" / "protocols" / f"{STUDY}.toml").consent
    body = {"accept": True, "version": consent.version, "text_hash": consent.text_hash}

    with studio(Path(tempfile.mkdtemp()), 9200) as client:
        client.get(f"/study/{STUDY}/join")  # the database opens and the study row exists before timing
        health = timed(lambda: client.get("/api/health"), 50)

        tokens = []

        def one_consent():
            client.cookies.clear()
            assert client.post(f"/study/{STUDY}/consent", json=body).status_code == 201
            tokens.append(client.cookies.get("dyad_study"))

        consents = timed(one_consent, min(args.consents, 12))
        db = client.app.state.registry.records.db
        study = db.create_study("bench", "bench", "0" * 64, "1")
        k = iter(range(10**6))
        durable = timed(lambda: db.enroll(study.id, f"D{next(k)}", "training", 0, os.urandom(32).hex(),
                                          ("1", "0" * 64), {}), 30)  # fmt: skip
        normal = timed(lambda: db.add_participant(study.id, f"N{next(k)}", "training"), 30)

        opened, free = [], []
        client.cookies.clear()
        for token in tokens[: args.sessions]:
            t0 = time.perf_counter()
            r = client.post(f"/study/{STUDY}/session", params={"token": token})
            opened.append((time.perf_counter() - t0) * 1e3)
            assert r.status_code == 200, r.text
            sid = r.json()["viewer"].split("/")[2].split("?")[0]
            client.post(f"/api/sessions/{sid}/stop", headers=EXP)
            t0 = time.perf_counter()
            r = client.post("/api/sessions", json={"scenario": "katana_pick_place"}, headers=EXP)
            free.append((time.perf_counter() - t0) * 1e3)
            client.post(f"/api/sessions/{r.json()['id']}/stop", headers=EXP)

    print(f"study path, {STUDY} (median of the runs; ratio against the baseline above it)")
    line("GET /api/health (baseline)", health)
    line("POST /study/{study}/consent", consents, statistics.median(health))
    line("Database.add_participant, synchronous=NORMAL (baseline)", normal)
    line("Database.enroll, 4 rows, synchronous=FULL", durable, statistics.median(normal))
    line("POST /api/sessions, free play (baseline)", free)
    line("POST /study/{study}/session, a live study session", opened, statistics.median(free))


if __name__ == "__main__":
    main()
