"""Running statistics of a feature (min, max, mean, std, count), updated a batch at a time: what
LeRobot's meta/stats.json holds, computed without keeping the frames."""

from __future__ import annotations

import numpy as np


class RunningStats:
    """Per-component statistics over axis 0 of each batch; `reduce` axes are pooled too (image pixels)."""

    def __init__(self, reduce: tuple[int, ...] = ()) -> None:
        self.reduce = reduce
        self.count = 0  # rows (frames)
        self._n = 0  # values pooled per component
        self._sum: np.ndarray | None = None
        self._sumsq: np.ndarray | None = None
        self._min: np.ndarray | None = None
        self._max: np.ndarray | None = None

    def update(self, batch: np.ndarray, weight: int = 1) -> None:
        """Add rows `batch` (each counted `weight` times: an image held over several frames)."""
        x = np.asarray(batch, dtype=np.float64)
        axes = (0, *self.reduce)
        pooled = int(np.prod([x.shape[a] for a in axes]))
        s, sq = x.sum(axis=axes) * weight, (x * x).sum(axis=axes) * weight
        lo, hi = x.min(axis=axes), x.max(axis=axes)
        if self._sum is None:
            self._sum, self._sumsq, self._min, self._max = s, sq, lo, hi
        else:
            self._sum, self._sumsq = self._sum + s, self._sumsq + sq
            self._min, self._max = np.minimum(self._min, lo), np.maximum(self._max, hi)
        self.count += x.shape[0] * weight
        self._n += pooled * weight

    def as_dict(self, shape: tuple[int, ...] | None = None) -> dict[str, list | int]:
        """min, max, mean, std (population) and count; `shape` reshapes each (images: (3, 1, 1))."""
        if self._sum is None:
            return {}
        mean = self._sum / self._n
        std = np.sqrt(np.maximum(self._sumsq / self._n - mean * mean, 0.0))

        def out(v: np.ndarray) -> list:
            return (v.reshape(shape) if shape else v).tolist()

        return {"min": out(self._min), "max": out(self._max), "mean": out(mean), "std": out(std), "count": [self.count]}
