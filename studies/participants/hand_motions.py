"""Hand motions the simulated participants share: straight lines at a hand's speed, and an object's carry.

The bottom of `studies.participants` (`helper`, `kinesthetic_teacher`, `gesture_participants`,
`dexter_teacher`, with the profile registry `profiles` on top): plain numpy, it
imports none of them.
"""

from __future__ import annotations

import numpy as np

CARRY_SPEED = 0.5  # how fast a hand moves an object [m/s]
LIFT = 0.12  # [m] above where the object was


def line(a: np.ndarray, b: np.ndarray, speed: float, dt: float) -> list[np.ndarray]:
    """Hand positions from a to b (a excluded, b included) at `speed` [m/s], one per control step `dt` [s]."""
    n = max(2, int(np.linalg.norm(b - a) / (speed * dt)))
    return [a + (b - a) * s for s in np.linspace(0.0, 1.0, n)[1:]]


def carry_path(start: np.ndarray, goal: np.ndarray, dt: float) -> list[np.ndarray]:
    """Hand positions to lift an object, move it over the goal and set it down, at CARRY_SPEED."""
    up = start + [0.0, 0.0, LIFT]
    over = np.array([goal[0], goal[1], up[2]])
    down = np.array([goal[0], goal[1], start[2]])
    return [p for a, b in ((start, up), (up, over), (over, down)) for p in line(a, b, CARRY_SPEED, dt)]
