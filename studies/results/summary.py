"""summary.json: per-phase outcomes of a headless run plus each protocol's key results (docs/summary.md)."""

from __future__ import annotations

import importlib
from collections import Counter, defaultdict
from typing import Any

from studies.protocols.protocol import Protocol
from studies.run.session import EpisodeResult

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


# protocol name -> "module:function" computing its key results from the run (imported when used):
# function(protocol, results, run) -> dict, where `run` holds what the runner kept (e.g. final learners).
KEY_RESULTS: dict[str, str] = {
    "pick_and_place": "studies.results.pick_and_place:key_results",
    "declarative": "studies.results.declarative:key_results",
    "gaze": "studies.results.gestures:key_results",
    "pointing": "studies.results.gestures:key_results",
}


def build_summary(
    protocol: Protocol, seed: int, results: dict[str, list[EpisodeResult]], run: dict[str, Any] | None = None
) -> dict[str, Any]:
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
        module, function = hook.split(":")
        summary.update(getattr(importlib.import_module(module), function)(protocol, results, run or {}))
    return summary
