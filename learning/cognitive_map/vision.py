"""Seed 002's focal vision: the colour of the can at the pick-up place and the white reward card.

The seed assumes the categorisation is already learned ("we use a simple visual categorization system"), so
these are fixed pixel rules on the monocular camera's RGB image, pure numpy. Calibrated on the studio's
80 × 60 pick-up camera: a can at the pick-up place covers ~6 % of the central region of interest, the
white card ~43 % of the whole image; nothing else in the scene is white or strongly red/green.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

REWARD_WHITE_FRACTION = 0.3  # "a large amount of white" in the view: reward r = 1
WHITE_LEVEL = 230  # a pixel is white when every channel is at least this
COLOUR_FRACTION = 0.02  # an object is seen when this fraction of the region's pixels has its colour
DEFAULT_REGION = (0.25, 0.75, 0.25, 0.75)  # (top, bottom, left, right) as fractions of the image
MIN_LEVEL = 80  # the dominant channel must be at least this bright
RED_DOMINANCE = 2.0  # red: r ≥ this × g and × b (a red can is ~(204, 20, 15))
GREEN_DOMINANCE = 1.5  # green: g ≥ this × r and × b (a green can is ~(25, 166, 38))
COLOURS = ("red", "green")


class VisionError(ValueError):
    """An image that is not (H, W, 3) or a region outside [0, 1]."""


def _check(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise VisionError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
    return rgb


def crop(rgb: np.ndarray, region: Sequence[float] | None = None) -> np.ndarray:
    """The region of interest (top, bottom, left, right as fractions of height and width)."""
    rgb = _check(rgb)
    top, bottom, left, right = DEFAULT_REGION if region is None else region
    if not (0.0 <= top < bottom <= 1.0 and 0.0 <= left < right <= 1.0):
        raise VisionError(f"region {tuple(region)} must be (top, bottom, left, right) with 0 ≤ top < bottom ≤ 1 …")
    h, w = rgb.shape[:2]
    r0, r1 = int(np.floor(top * h)), max(int(np.ceil(bottom * h)), int(np.floor(top * h)) + 1)
    c0, c1 = int(np.floor(left * w)), max(int(np.ceil(right * w)), int(np.floor(left * w)) + 1)
    return rgb[r0:r1, c0:c1]


def colour_fractions(rgb: np.ndarray, region: Sequence[float] | None = None) -> dict[str, float]:
    """Fraction of the region's pixels that read red and green (channel dominance, a crude hue test)."""
    roi = crop(rgb, region).astype(np.int32)
    r, g, b = roi[..., 0], roi[..., 1], roi[..., 2]
    red = (r >= MIN_LEVEL) & (r >= RED_DOMINANCE * g) & (r >= RED_DOMINANCE * b)
    green = (g >= MIN_LEVEL) & (g >= GREEN_DOMINANCE * r) & (g >= GREEN_DOMINANCE * b)
    return {"red": float(red.mean()), "green": float(green.mean())}


def colour_category(
    rgb: np.ndarray, region: Sequence[float] | None = None, min_fraction: float = COLOUR_FRACTION
) -> str | None:
    """ "red", "green" or None: which coloured object is at the pick-up place (the larger one if both)."""
    fractions = colour_fractions(rgb, region)
    best = max(COLOURS, key=lambda c: fractions[c])
    return best if fractions[best] >= min_fraction else None


def white_fraction(rgb: np.ndarray) -> float:
    """Fraction of the whole image's pixels with every channel ≥ WHITE_LEVEL."""
    rgb = _check(rgb)
    return float((rgb >= WHITE_LEVEL).all(axis=-1).mean())


def sees_reward(rgb: np.ndarray, threshold: float = REWARD_WHITE_FRACTION) -> bool:
    """The reward signal r(t) of eq. 3: a large amount of white (the card) fills the view."""
    return white_fraction(rgb) >= threshold
