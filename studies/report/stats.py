"""The statistics of the report: Wilson score intervals for success rates, and rates by group.

000 Fig. 7 compares success rates with a random baseline (0.25: one of four objects); with the few
episodes a study has, the normal approximation misbehaves near 0 and 1, so intervals are Wilson's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

RANDOM_BASELINE = 0.25  # 000 Fig. 7: one object of four by chance
Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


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


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when there is no trial."""
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be within 0..n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # The interval holds p exactly; rounding can put a bound a hair on the wrong side of 0, p or 1.
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def rate_of(label: str, outcomes: Iterable[bool | None]) -> Rate:
    """The success rate over the episodes that were judged (None: the episode does not say)."""
    judged = [bool(o) for o in outcomes if o is not None]
    k, n = sum(judged), len(judged)
    return Rate(label, k, n, *wilson_interval(k, n))


def rates_by(labels: Sequence[str], outcomes: Sequence[bool | None]) -> list[Rate]:
    """One Rate per label, in the order labels first appear."""
    order = list(dict.fromkeys(labels))
    return [rate_of(lab, [o for l2, o in zip(labels, outcomes, strict=True) if l2 == lab]) for lab in order]
