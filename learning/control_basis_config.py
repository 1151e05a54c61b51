"""A ControlBasisConfig from a protocol's free-form `[learner.config]` table, strictly: unknown keys are
refused with the list of valid ones (nested tables for `perception` and `look_around`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from learning.control_basis import ControlBasisError
from learning.control_basis_background import LookAroundConfig
from learning.control_basis_learner import ControlBasisConfig
from learning.perception import PerceptionConfig
from learning.q_learning import IntrinsicReward

NESTED = {"perception": PerceptionConfig, "look_around": LookAroundConfig, "reward": IntrinsicReward}


def _build(cls, table: Mapping[str, Any], where: str):
    valid = {f.name: f for f in fields(cls)}
    out = {}
    for key, value in table.items():
        if key not in valid:
            raise ControlBasisError(f"{where}: unknown key {key!r}; keys: {sorted(valid)}")
        if key in NESTED and where == "learner.config":
            out[key] = _build(NESTED[key], value, f"{where}.{key}")
        elif isinstance(value, list):
            out[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        elif key == "cameras":
            out[key] = {k: tuple(v) for k, v in value.items()}
        else:
            out[key] = value
    return replace(cls(), **out)


def config_from_mapping(table: Mapping[str, Any]) -> ControlBasisConfig:
    return _build(ControlBasisConfig, table, "learner.config")
