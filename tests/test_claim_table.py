"""The per-claim table of a sweep: each seed judged by its protocol's results-script check, the failing
seeds named with the values that failed them, a failed run counted against every claim."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from studies.results.claim_table import claim_rows, main, markdown, sweep_summaries

GOOD = {
    "reproduction_accuracy": 1.0, "post_reversal_accuracy": 0.95, "reversal_rewards_to_switch": 2,
    "states_near_pickup": 30, "states_between_boxes": 20,
}  # fmt: skip


def _sweep(folder: Path, summaries: dict[int, dict | None]) -> Path:
    seeds = []
    for seed, summary in summaries.items():
        if summary is not None:
            (folder / f"seed-{seed}").mkdir(parents=True)
            (folder / f"seed-{seed}" / "summary.json").write_text(json.dumps(summary))
        seeds.append({"seed": seed, "folder": f"seed-{seed}", "status": "ran" if summary else "failed"})
    sweep = {"protocol": "pick_and_place", "protocol_hash": "ab" * 32, "seeds": seeds}
    (folder / "sweep.json").write_text(json.dumps(sweep))
    return folder


def test_the_table_counts_each_claim_and_says_why_a_seed_fails_it(tmp_path, capsys):
    folder = _sweep(
        tmp_path,
        {
            20: GOOD,
            21: {**GOOD, "reproduction_accuracy": 0.75},
            22: {**GOOD, "states_near_pickup": 10},
            23: None,  # the run failed: no summary
        },
    )
    _, summaries = sweep_summaries(folder)
    rows = {claim: (held, n, fails) for claim, held, n, fails in claim_rows("pick_and_place", summaries)}
    assert rows["reproduction_accuracy ≥ 0.9"] == (
        2,
        4,
        "21 (reproduction_accuracy 0.75); 23 (no summary: the run failed)",
    )
    assert rows["states_near_pickup > states_between_boxes"] == (
        2, 4, "22 (states_near_pickup 10, states_between_boxes 20); 23 (no summary: the run failed)",
    )  # fmt: skip
    assert rows["post_reversal_accuracy ≥ 0.9"][:2] == (3, 4)
    table = markdown(claim_rows("pick_and_place", summaries))
    assert table.splitlines()[0] == "| claim | seeds it holds on (of 4) | seeds it fails on and why |"
    assert main([str(folder)]) == 0
    assert "| reversal_rewards_to_switch ≤ 3 | 3 | 23 (no summary: the run failed) |" in capsys.readouterr().out


def test_a_protocol_without_claims_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a seed protocol"):
        claim_rows("demo", [(0, GOOD)])
