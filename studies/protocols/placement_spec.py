"""`[phases.placement]`: where one object is put at the start of each episode of a phase.

A uniform box, a fixed pose, or a mixture of those drawn by weight, or (`block`) in shuffled blocks that
give each component its share of every block exactly (studies/protocols/schedule.py draws them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from studies.protocols.table import REQUIRED, Table

DISTRIBUTIONS = ("uniform", "fixed", "mixture")


@dataclass(frozen=True)
class PlacementComponent:
    """A uniform box or a fixed pose; each axis is (low, high), with low == high for a fixed value."""

    distribution: str  # "uniform" | "fixed"
    x: tuple[float, float]  # [m]
    y: tuple[float, float]  # [m]
    yaw: tuple[float, float] = (0.0, 0.0)  # [rad]
    weight: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        if self.distribution == "fixed":
            return {"distribution": "fixed", "x": self.x[0], "y": self.y[0], "yaw": self.yaw[0]}
        return {"distribution": "uniform", "x": list(self.x), "y": list(self.y), "yaw": list(self.yaw)}


@dataclass(frozen=True)
class Placement:
    """Where one object is put at the start of each episode; a single component unless a mixture."""

    object: str
    distribution: str
    components: tuple[PlacementComponent, ...]
    block: int | None = None  # mixture only: episodes per shuffled balanced block (None: drawn by weight)

    def block_counts(self) -> list[int]:
        """How many episodes of each block take each component (weight / total weight × block)."""
        total = sum(c.weight for c in self.components)
        return [int(round(c.weight / total * (self.block or 0))) for c in self.components]

    def to_dict(self) -> dict[str, Any]:
        if self.distribution == "mixture":
            comps = [{"weight": c.weight, **c.to_dict()} for c in self.components]
            out = {"object": self.object, "distribution": "mixture", "components": comps}
            return out if self.block is None else {**out, "block": self.block}  # the hash of files without it stays
        return {"object": self.object, **self.components[0].to_dict()}


def _axis(t: Table, key: str, distribution: str, required: bool) -> tuple[float, float]:
    default = REQUIRED if required else (0.0 if distribution == "fixed" else [0.0, 0.0])
    if distribution == "fixed":
        v = t.number(key, default)
        return (v, v)
    allowed = "[low, high]: two finite numbers with low <= high"
    value = t._get(key, (list,), allowed, default)
    if len(value) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        t.fail(key, f"expected {allowed}, got {value!r}", allowed)
    low, high = float(value[0]), float(value[1])
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        t.fail(key, f"low > high or not finite: {value!r}", allowed)
    return (low, high)


def _component(t: Table, distribution: str, weight: float = 1.0) -> PlacementComponent:
    x, y = _axis(t, "x", distribution, True), _axis(t, "y", distribution, True)
    return PlacementComponent(distribution, x, y, _axis(t, "yaw", distribution, False), weight)


def parse_placement(t: Table) -> Placement:
    """A phase's `[phases.placement]`: one object's uniform box, fixed pose or mixture of those."""
    obj, distribution = t.name("object"), t.string("distribution", choices=DISTRIBUTIONS)
    if distribution != "mixture":
        Table(t.file, t.path, t.data, ("object", "distribution", "x", "y", "yaw"))
        return Placement(obj, distribution, (_component(t, distribution),))
    Table(t.file, t.path, t.data, ("object", "distribution", "components", "block"))
    comps = []
    for c in t.tables("components", ("weight", "distribution", "x", "y", "yaw")):
        kind = c.string("distribution", choices=("uniform", "fixed"))
        comps.append(_component(c, kind, c.number("weight", positive=True)))
    if not comps:
        t.fail("components", "a mixture needs at least one component", "one or more component tables")
    block = t.integer("block", 1, None) if "block" in t.data else None
    placement = Placement(obj, distribution, tuple(comps), block)
    if block is not None:
        total = sum(c.weight for c in comps)
        if any(abs(c.weight / total * block - n) > 1e-9 for c, n in zip(comps, placement.block_counts(), strict=True)):
            shares = [round(c.weight / total, 6) for c in comps]
            allowed = "a block whose share of each component is a whole number"
            t.fail("block", f"{block} episodes do not split into the shares {shares}", allowed)
    return placement
