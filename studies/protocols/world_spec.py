"""The `[world]` section of a protocol (format 2): how the study's simulated world is built.

    [world]                              # optional; every key optional
    camera = { width = 320, height = 240 }   # the robot's camera images [px], both keys
    image_hz = 10.0                      # how often the cameras render [Hz], 0 < image_hz <= 100

A key left out means the world's default (`sim.world.WorldConfig`: 80 x 60 px at 10 Hz). Only the keys
that are given go into `Protocol.to_dict()` (and the hash), so a format 1 protocol, which has no
`[world]`, keeps its hash. `studies.run.runner.world_config_for(protocol)` turns the section into the
`WorldConfig` that headless runs and live study sessions both build their world from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from studies.protocols.table import Table

WORLD_KEYS = ("camera", "image_hz")
CAMERA_KEYS = ("width", "height")
IMAGE_WIDTH = (16, 1280)  # [px], inclusive: what the offscreen renderer and perception are sized for
IMAGE_HEIGHT = (12, 960)  # [px]
MAX_IMAGE_HZ = 100.0  # the control rate: a world step is 10 ms, rendering faster shows nothing new
WORLD_SINCE = 2  # the first format_version with a [world] section


@dataclass(frozen=True)
class WorldSpec:
    """What a protocol says about its world; None: the world's default."""

    image_width: int | None = None  # [px]
    image_height: int | None = None  # [px]
    image_hz: float | None = None  # [Hz]

    def to_dict(self) -> dict[str, Any]:
        """The given keys only, shaped like the file (empty for a protocol without `[world]`)."""
        out: dict[str, Any] = {}
        if self.image_width is not None:
            out["camera"] = {"width": self.image_width, "height": self.image_height}
        if self.image_hz is not None:
            out["image_hz"] = self.image_hz
        return out

    def world_config_overrides(self) -> dict[str, Any]:
        """Keyword arguments for `sim.world.WorldConfig` (only those the protocol sets)."""
        out: dict[str, Any] = {}
        if self.image_width is not None:
            out.update(image_width=self.image_width, image_height=self.image_height)
        if self.image_hz is not None:
            out["camera_rate_hz"] = self.image_hz
        return out


def _bounded_int(t: Table, key: str, bounds: tuple[int, int]) -> int:
    low, high = bounds
    allowed = f"an integer in [{low}, {high}]"
    value = t._get(key, (int,), allowed, None)
    if value is None:
        t.fail(key, "missing required key", allowed)
    if not low <= value <= high:
        t.fail(key, f"out of range: {value}", allowed)
    return value


def parse_world(t: Table, format_version: int) -> WorldSpec:
    """Validate a `[world]` table (its `Table` already rejects unknown keys) into a WorldSpec."""
    if format_version < WORLD_SINCE:
        t.fail("", f"a [world] section needs format_version = {WORLD_SINCE}", f"format_version = {WORLD_SINCE}")
    width = height = None
    if "camera" in t.data:
        camera = t.table("camera", CAMERA_KEYS)
        width, height = _bounded_int(camera, "width", IMAGE_WIDTH), _bounded_int(camera, "height", IMAGE_HEIGHT)
    image_hz = None
    if "image_hz" in t.data:
        image_hz = t.number("image_hz", positive=True)
        if image_hz > MAX_IMAGE_HZ:
            t.fail("image_hz", f"out of range: {image_hz}", f"a number in (0, {MAX_IMAGE_HZ:g}]")
    return WorldSpec(width, height, image_hz)
