"""What sweep.json says of each seed and of the seeds together: a summary's key results, and on how many
seeds each claim of a seed paper holds, judged by its results script's own checks (`studies.results`)."""

from __future__ import annotations

import importlib
from typing import Any

# protocol name -> "module:function(summary) -> {claim: holds}" (imported when used)
CLAIM_CHECKS: dict[str, str] = {
    "declarative": "studies.results.declarative:check",
    "pick_and_place": "studies.results.pick_and_place:check",
    "gaze": "studies.results.gestures:gaze_claims",
    "pointing": "studies.results.gestures:pointing_claims",
}
ABOUT_THE_RUN = ("summary_version", "protocol", "protocol_version", "protocol_hash", "seed")
SHORT_LIST = 8  # a list of scalars up to this long is a key result (a policy, an interval); longer is data


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def key_results(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's results that fit a table: each phase's success rate and mean reward, and every
    scalar or short list of scalars the protocol's key results hold (not the per-episode data)."""
    out: dict[str, Any] = {
        f"{phase}.{k}": v[k] for phase, v in summary.get("phases", {}).items() for k in ("success_rate", "mean_reward")
    }
    for name, value in summary.items():
        if name in ABOUT_THE_RUN or name == "phases":
            continue
        if _scalar(value) or (isinstance(value, list) and len(value) <= SHORT_LIST and all(map(_scalar, value))):
            out[name] = value
    return out


def claim_check(protocol_name: str):
    """The results script's check of one seed's summary for this protocol, or None (not a seed protocol)."""
    hook = CLAIM_CHECKS.get(protocol_name)
    if hook is None:
        return None
    module, function = hook.split(":")
    return getattr(importlib.import_module(module), function)


def count_claims(protocol_name: str, summaries: list[tuple[int, dict[str, Any]]]) -> dict[str, Any] | None:
    """For each claim: the seeds it holds on, of how many judged; None for a protocol without claims. A
    summary the check cannot read (a key missing, a result absent) holds no claim; its seed is named."""
    check = claim_check(protocol_name)
    if check is None:
        return None
    claims: dict[str, dict[str, Any]] = {}
    unreadable = []
    for seed, summary in summaries:
        try:
            verdicts = check(summary)
        except (KeyError, TypeError, ValueError, AttributeError):
            unreadable.append(seed)
            continue
        for name, holds in verdicts.items():
            entry = claims.setdefault(name, {"holds_on": 0, "seeds": 0, "holds_on_seeds": []})
            entry["seeds"] += 1
            if holds:
                entry["holds_on"] += 1
                entry["holds_on_seeds"].append(seed)
    for entry in claims.values():
        entry["seeds"] += len(unreadable)
    return {"by_claim": claims, "seeds_judged": len(summaries), "unreadable_seeds": unreadable}
