"""Views of the empty table for background subtraction: the head visits a grid of configurations and, at
each, once it is still and a fresh image has come in, stores the views as trusted (of the empty scene).

DESIGN §5 asks which of the two readings a study takes: here the background is learned while the table
is empty (a person has taken the ball away), never rendered with the objects hidden, so the learner
reads nothing but its own cameras.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LookAroundConfig:
    pans: tuple[float, ...] = tuple(np.round(np.arange(-1.0, 1.001, 0.2), 3))  # [rad]
    tilts: tuple[float, ...] = (0.3, 0.5, 0.7, 0.9, 1.1)  # [rad]
    wait_s: float = 4.0  # the person clears the table first (about 2 s) [s]
    settle_s: float = 0.15  # still this long before a view is taken [s]
    tolerance: float = 0.01  # [rad] of the head from its target
    still_speed: float = 0.02  # [rad/s]


class LookAround:
    """A head routine, not an action of the MDP: `step(frame)` gives the head target, or None when done."""

    def __init__(self, config: LookAroundConfig | None = None):
        self.config = c = config or LookAroundConfig()
        self.grid = np.array([(p, t) for k, t in enumerate(c.tilts) for p in (c.pans if k % 2 == 0 else c.pans[::-1])])
        self.views = 0

    def start(self, frame: Any) -> None:
        self.t0, self.i, self.still_since, self.views = float(frame.time), 0, None, 0

    @property
    def done(self) -> bool:
        return self.i >= len(self.grid)

    def step(self, frame: Any, perception: Any) -> np.ndarray | None:
        c = self.config
        if self.done:
            return None
        if frame.time - self.t0 < c.wait_s:
            return self.grid[0]
        target = self.grid[self.i]
        head = np.asarray(frame.joint_pos["head"], float)
        still = np.abs(head - target).max() < c.tolerance and np.abs(frame.joint_vel["head"]).max() < c.still_speed
        if not still:
            self.still_since = None
            return target
        if self.still_since is None:
            self.still_since = float(frame.time)
        fresh = frame.image_time is not None and frame.image_time >= self.still_since + c.settle_s
        if fresh:
            perception.learn_background(frame, trusted=True)
            self.views += 1
            self.i, self.still_since = self.i + 1, None
            return None if self.done else self.grid[self.i]
        return target
