"""An object's colour test (chromaticity near its own, bright enough) per 24-bit RGB colour, memoised.

The test depends on a pixel's colour alone, and a rendered scene shows a few thousand colours again and
again: each colour is tested once, by the same float64 arithmetic as on a whole image (so the mask is
the same, bit for bit), and an image's mask is then a table lookup.
"""

from __future__ import annotations

import numpy as np

UNKNOWN, NO, YES = 0, 1, 2


def colour_test(rgb: np.ndarray, want: np.ndarray, tolerance: float, min_brightness: float) -> np.ndarray:
    """(..., 3) uint8 colours -> (...) bool: rgb / (r + g + b) within `tolerance` of `want`, r + g + b above
    `min_brightness`."""
    rgb = rgb.astype(float)
    total = rgb.sum(axis=-1)
    chroma = rgb / np.maximum(total, 1e-9)[..., None]
    return (np.linalg.norm(chroma - want, axis=-1) < tolerance) & (total > min_brightness)


class ColourTable:
    def __init__(self, want, tolerance: float, min_brightness: float):
        self.want = np.asarray(want, float)
        self.tolerance, self.min_brightness = float(tolerance), float(min_brightness)
        self._table = np.zeros(1 << 24, np.uint8)  # UNKNOWN; pages the process never touches stay unmapped

    def mask(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (H, W) bool: `colour_test` of every pixel."""
        packed = (image[..., 0].astype(np.int32) << 16) | (image[..., 1].astype(np.int32) << 8) | image[..., 2]
        state = self._table[packed]
        unknown = state == UNKNOWN
        if unknown.any():
            colours = np.unique(packed[unknown])
            rgb = np.stack(((colours >> 16) & 255, (colours >> 8) & 255, colours & 255), axis=-1).astype(np.uint8)
            self._table[colours] = np.where(colour_test(rgb, self.want, self.tolerance, self.min_brightness), YES, NO)
            state = self._table[packed]
        return state == YES
