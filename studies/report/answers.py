"""The report's questionnaire answers: one tidy row per answered item (answers.csv) and a summary per scale.

Godspeed (Bartneck et al. 2009) is summarised per sub-scale as each participant's mean of its items
(1-5), NASA-TLX (Hart & Staveland 1988) per subscale and as the unweighted mean of the six ("raw_tlx",
0-100); other numeric items per item, choice items as counts. Drafts (blocks not submitted) are in the
CSV with `complete` false and left out of the summary.
"""

from __future__ import annotations

import statistics
from collections import Counter, defaultdict
from typing import Any

from studies.questionnaires.blocks import GODSPEED, NASA_TLX
from studies.questionnaires.scoring import scores

ANSWER_COLUMNS = (
    "study_id", "study", "protocol", "participant", "role", "group",
    "questionnaire", "block", "item", "scale", "value", "complete", "answered_at",
)  # fmt: skip
SUMMARY_COLUMNS = ("questionnaire", "measure", "n", "mean", "sd", "min", "max", "counts")


def _scale(block: str, item: str) -> str:
    if block == "godspeed":
        return next((s for s in GODSPEED if item.startswith(f"{s}_")), "")
    return item if block == "nasa_tlx" and item in NASA_TLX else ""


def answer_rows(study, answers: list) -> list[dict[str, Any]]:
    """Every answer of (participant, answers row) pairs, one row per item; a multiple choice joined by ';'."""
    rows = []
    for person, row in answers:
        for item, value in row.answers.items():
            rows.append({
                "study_id": study.id, "study": study.name, "protocol": study.protocol_name,
                "participant": person.code, "role": person.role, "group": person.group,
                "questionnaire": row.questionnaire, "block": row.block, "item": item,
                "scale": _scale(row.block, item), "value": ";".join(value) if isinstance(value, list) else value,
                "complete": row.complete, "answered_at": (row.completed_at or row.updated_at).isoformat(),
            })  # fmt: skip
    return rows


def _numbers(name: str, measure: str, values: list[float]) -> dict[str, Any]:
    return {"questionnaire": name, "measure": measure, "n": len(values), "mean": statistics.fmean(values),
            "sd": statistics.stdev(values) if len(values) > 1 else None, "min": min(values), "max": max(values),
            "counts": ""}  # fmt: skip


def answer_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per questionnaire: each scale's (or numeric item's) participants' scores, or a choice item's counts."""
    out = []
    done = [r for r in rows if r["complete"]]
    for name in dict.fromkeys(r["questionnaire"] for r in done):
        mine = [r for r in done if r["questionnaire"] == name]
        block = mine[0]["block"]
        if block in ("godspeed", "nasa_tlx"):
            given = defaultdict(dict)  # participant -> item -> value
            for r in mine:
                given[r["participant"]][r["item"]] = r["value"]
            per = defaultdict(list)  # measure -> each participant's score
            for answers in given.values():
                for measure, score in scores(block, answers).items():
                    per[measure].append(score)
            out.extend(_numbers(name, measure, values) for measure, values in per.items())
            continue
        for item in dict.fromkeys(r["item"] for r in mine):
            values = [r["value"] for r in mine if r["item"] == item]
            if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
                out.append(_numbers(name, item, [float(v) for v in values]))
            else:
                counts = Counter(c for v in values for c in str(v).split(";")) if values else Counter()
                shown = ", ".join(f"{k} {n}" for k, n in counts.most_common(8))
                out.append({"questionnaire": name, "measure": item, "n": len(values), "mean": None, "sd": None,
                            "min": None, "max": None, "counts": shown})  # fmt: skip
    return out
