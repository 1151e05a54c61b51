"""summary.json: per-phase outcomes of a headless run plus each protocol's key results (docs/summary.md)."""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable
from typing import Any

from studies.protocol import Protocol
from studies.session import EpisodeResult

SUMMARY_VERSION = 1


def phase_outcomes(results: dict[str, list[EpisodeResult]]) -> dict[str, dict[str, Any]]:
    """For each phase: episodes, outcome counts, mean reward, success rate (over episodes that say)."""
    by_phase: dict[str, list[EpisodeResult]] = defaultdict(list)
    for episodes in results.values():
        for r in episodes:
            by_phase[r.phase].append(r)
    out = {}
    for phase, eps in by_phase.items():
        judged = [r.success for r in eps if r.success is not None]
        out[phase] = {
            "episodes": len(eps),
            "outcomes": dict(sorted(Counter(r.outcome for r in eps).items())),
            "mean_reward": round(sum(r.reward for r in eps) / len(eps), 6),
            "success_rate": round(sum(judged) / len(judged), 6) if judged else None,
        }
    return out


# protocol name -> key results computed from the episode results (the seeds' learners add theirs).
KEY_RESULTS: dict[str, Callable[[Protocol, dict[str, list[EpisodeResult]]], dict[str, Any]]] = {}


def build_summary(protocol: Protocol, seed: int, results: dict[str, list[EpisodeResult]]) -> dict[str, Any]:
    summary = {
        "summary_version": SUMMARY_VERSION,
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "protocol_hash": protocol.hash,
        "seed": seed,
        "participants": len(results),
        "phases": phase_outcomes(results),
    }
    hook = KEY_RESULTS.get(protocol.name)
    if hook is not None:
        summary.update(hook(protocol, results))
    return summary
