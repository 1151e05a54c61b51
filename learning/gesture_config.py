"""A GestureConfig from a protocol's `[learner.config]` table, strictly: unknown keys are refused with the
list of valid ones (nested tables `perception`, `perception.base` and `look_around`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from learning.control_basis import ControlBasisError
from learning.control_basis_background import LookAroundConfig
from learning.gesture_learner import GestureConfig
from learning.gesture_perception import GesturePerceptionConfig
from learning.perception import PerceptionConfig

NESTED = {"perception": GesturePerceptionConfig, "look_around": LookAroundConfig, "base": PerceptionConfig}
IGNORED = ("camera",)  # read by the runner for the world's cameras, not by the learner


def _build(cls, table: Mapping[str, Any], where: str):
    valid = {f.name for f in fields(cls)}
    out = {}
    for key, value in table.items():
        if key not in valid:
            raise ControlBasisError(f"{where}: unknown key {key!r}; keys: {sorted(valid)}")
        if key in NESTED and isinstance(value, Mapping) and key != "objects":
            out[key] = _build(NESTED[key], value, f"{where}.{key}")
        elif key in ("objects", "cameras") and isinstance(value, Mapping):
            out[key] = {k: tuple(v) for k, v in value.items()}
        elif isinstance(value, list):
            out[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        else:
            out[key] = value
    return replace(cls(), **out)


def gesture_config_from_mapping(table: Mapping[str, Any]) -> GestureConfig:
    return _build(GestureConfig, {k: v for k, v in table.items() if k not in IGNORED}, "learner.config")
