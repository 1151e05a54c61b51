"""A GestureConfig from a protocol's `[learner.config]` table, strictly (learning.learner_config): unknown
keys, wrong types and values out of range are refused with the key path and what is valid; nested tables
`perception`, `perception.base` and `look_around`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from learning.control_basis.background import LookAroundConfig
from learning.control_basis.config import LOOK_AROUND_CHECKS, PERCEPTION_CHECKS
from learning.control_basis.perception import PerceptionConfig
from learning.gestures.learner import GestureConfig
from learning.gestures.perception import FEATURES, GesturePerceptionConfig
from learning.learner_config import (
    AT_LEAST_ONE,
    NON_NEGATIVE,
    NON_POSITIVE,
    NOT_EMPTY,
    POSITIVE,
    UNIT,
    Check,
    parse_config,
)

CHECKS: dict[type, dict[str, Check]] = {
    GestureConfig: {
        **dict.fromkeys(("alpha", "gamma", "epsilon", "lam"), UNIT),
        "action_cost": NON_POSITIVE,
        "dt": POSITIVE,
        **dict.fromkeys(("max_actions", "max_action_steps", "reach_steps", "min_per_class"), AT_LEAST_ONE),
        "look_s": NON_NEGATIVE,
        "objects": NOT_EMPTY,
        "boundary": (
            f"[feature, threshold [m], success below], feature one of {', '.join(FEATURES)}",
            lambda b: b[0] in FEATURES,
        ),
    },
    GesturePerceptionConfig: {
        "objects": NOT_EMPTY,
        **dict.fromkeys(("tolerance", "min_brightness", "min_area_px"), NON_NEGATIVE),
        **dict.fromkeys(("max_area", "smoothing", "silhouette"), UNIT),
        **dict.fromkeys(("ray_gap", "jump"), POSITIVE),
    },
    PerceptionConfig: PERCEPTION_CHECKS,
    LookAroundConfig: LOOK_AROUND_CHECKS,
}


def gesture_config_from_mapping(table: Mapping[str, Any]) -> GestureConfig:
    return parse_config(GestureConfig, table, CHECKS)
