"""Scores of a submitted ready block: Godspeed per sub-scale, NASA-TLX per subscale and its raw total.

Godspeed (Bartneck et al. 2009): a sub-scale's score is the mean of its items (1-5) the participant
answered. NASA-TLX (Hart & Staveland 1988): the six ratings (0-100) and `raw_tlx`, their unweighted mean
(no pairwise weighting is asked), given once all six are there. Blocks of the protocol's own items have
no scores: their answers are reported item by item.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping
from typing import Any

from studies.questionnaires.blocks import GODSPEED, NASA_TLX


def scores(block: str, answers: Mapping[str, Any]) -> dict[str, float]:
    """Sub-scale -> score of one participant's answers to a ready block; {} for any other block."""
    if block == "godspeed":
        out = {}
        for scale, pairs in GODSPEED.items():
            values = [answers[f"{scale}_{k}"] for k in range(1, len(pairs) + 1) if f"{scale}_{k}" in answers]
            if values:
                out[scale] = statistics.fmean(values)
        return out
    if block == "nasa_tlx":
        out = {key: float(answers[key]) for key in NASA_TLX if key in answers}
        if len(out) == len(NASA_TLX):
            out["raw_tlx"] = statistics.fmean(out.values())
        return out
    return {}
