"""The statistics of the report: Wilson score intervals for success rates, and rates by group.

000 Fig. 7 compares success rates with a random baseline (each phase's own: studies/report/chance.py); with
the few episodes a study has, the normal approximation misbehaves near 0 and 1, so intervals are Wilson's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Rate:
    """Successes of `n` judged episodes, the rate and its Wilson interval."""

    label: str
    successes: int
    n: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else math.nan


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (scipy's); (0, 1) when there is no trial."""
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be within 0..n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest  # scipy takes a third of a second to import; the report needs it

    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def rate_of(label: str, outcomes: Iterable[bool | None]) -> Rate:
    """The success rate over the episodes that were judged (None: the episode does not say)."""
    judged = [bool(o) for o in outcomes if o is not None]
    k, n = sum(judged), len(judged)
    return Rate(label, k, n, *wilson_interval(k, n))


def rates_by(labels: Sequence[str], outcomes: Sequence[bool | None]) -> list[Rate]:
    """One Rate per label, in the order labels first appear."""
    order = list(dict.fromkeys(labels))
    return [rate_of(lab, [o for l2, o in zip(labels, outcomes, strict=True) if l2 == lab]) for lab in order]
