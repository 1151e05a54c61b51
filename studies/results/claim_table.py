"""The per-claim table of a seed sweep, for a protocol's page in docs/: "claim | seeds it holds on (of N) |
seeds it fails on and why", each seed judged by its results script's own check (`sweep_claims`).

    python -m studies.results.claim_table DIR      # DIR: the --out of `dyad run PROTOCOL --seeds A-B`

A results module says why a claim failed on a seed by one of two hooks, looked up beside its check:
`why(claim, summary) -> str` (a sentence), or `CLAIM_VALUES = {claim: (summary key, ...)}` (the values the
check reads, printed as `key value`). Without either the failing seeds are listed bare. Shared by every
seed protocol's results script (declarative, gestures, pick_and_place).
"""

from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from studies.run.sweep_claims import CLAIM_CHECKS, claim_check


def _reasoner(protocol: str) -> Callable[[str, dict[str, Any]], str]:
    """The results module's way of saying why `claim` failed on a summary ("" when it has none)."""
    module = importlib.import_module(CLAIM_CHECKS[protocol].split(":")[0])
    why = getattr(module, "why", None)
    if callable(why):
        return why
    values: dict[str, tuple[str, ...]] = getattr(module, "CLAIM_VALUES", {})

    def from_values(claim: str, summary: dict[str, Any]) -> str:
        return ", ".join(f"{key} {summary.get(key)}" for key in values.get(claim, ()))

    return from_values


def sweep_summaries(folder: Path) -> tuple[dict[str, Any], list[tuple[int, dict[str, Any] | None]]]:
    """The sweep's sweep.json and, for each of its seeds, its summary (None: the seed failed or has none)."""
    sweep = json.loads((folder / "sweep.json").read_text())
    out = []
    for entry in sweep["seeds"]:
        file = folder / entry["folder"] / "summary.json" if entry.get("folder") else None
        out.append((entry["seed"], json.loads(file.read_text()) if file and file.is_file() else None))
    return sweep, out


def claim_rows(protocol: str, summaries: list[tuple[int, dict[str, Any] | None]]) -> list[tuple[str, int, int, str]]:
    """For each claim: its name, the seeds it holds on, the seeds judged, and the failing seeds with why."""
    check = claim_check(protocol)
    if check is None:
        raise ValueError(f"{protocol!r} is not a seed protocol: it has no claims")
    why = _reasoner(protocol)
    verdicts: dict[int, dict[str, bool] | None] = {}
    for seed, summary in summaries:
        try:
            verdicts[seed] = check(summary) if summary is not None else None
        except (KeyError, TypeError, ValueError, AttributeError):
            verdicts[seed] = None  # a summary the check cannot read holds no claim
    claims = list(dict.fromkeys(name for v in verdicts.values() if v for name in v))
    by_seed = dict(summaries)
    rows = []
    for claim in claims:
        held, failures = 0, []
        for seed, verdict in verdicts.items():
            if verdict is not None and verdict.get(claim):
                held += 1
                continue
            summary = by_seed[seed]
            if summary is None:
                reason = "no summary: the run failed"
            else:
                reason = "unreadable summary" if verdict is None else why(claim, summary)
            failures.append(f"{seed} ({reason})" if reason else str(seed))
        rows.append((claim, held, len(verdicts), "; ".join(failures) or "none"))
    return rows


def markdown(rows: list[tuple[str, int, int, str]]) -> str:
    n = max((r[2] for r in rows), default=0)
    lines = [f"| claim | seeds it holds on (of {n}) | seeds it fails on and why |", "|---|---|---|"]
    lines += [f"| {claim} | {held} | {fails} |" for claim, held, _, fails in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The per-claim table (markdown) of a seed sweep's folder.")
    parser.add_argument("folder", type=Path, help="the --out of `dyad run PROTOCOL --seeds A-B`")
    args = parser.parse_args(argv)
    sweep, summaries = sweep_summaries(args.folder)
    seeds = [s for s, _ in summaries]
    print(f"{sweep['protocol']}, seeds {', '.join(map(str, seeds))} (protocol hash {sweep['protocol_hash'][:12]})\n")
    print(markdown(claim_rows(sweep["protocol"], summaries)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
