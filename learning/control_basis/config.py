"""A ControlBasisConfig from a protocol's `[learner.config]` table, strictly (learning.learner_config): unknown
keys, wrong types and values out of range are refused with the key path and what is valid; nested tables
for `perception`, `look_around` and `reward`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from learning.control_basis.background import LookAroundConfig
from learning.control_basis.learner import ControlBasisConfig
from learning.control_basis.perception import PerceptionConfig
from learning.learner_config import (
    AT_LEAST_ONE,
    EACH_UNIT,
    NON_NEGATIVE,
    NON_POSITIVE,
    NOT_EMPTY,
    POSITIVE,
    UNIT,
    Check,
    parse_config,
)
from learning.q_learning import IntrinsicReward

PERCEPTION_CHECKS: dict[str, Check] = {
    "fovy_deg": ("a number in (0, 180)", lambda v: 0 < v < 180),
    "process_width": AT_LEAST_ONE,
    "threshold": ("a number in [0, 255]", lambda v: 0 <= v <= 255),
    "min_area": UNIT,
    "other_min_area": UNIT,
    "object_chromaticity": EACH_UNIT,
    "position_smoothing": UNIT,
    "silhouette": UNIT,
    "position_jump": POSITIVE,
    "ray_gap": POSITIVE,
    **dict.fromkeys(
        (
            "chromaticity_tolerance",
            "min_brightness",
            "still_speed",
            "background_offset",
            "contact_force",
            "release_force",
        ),
        NON_NEGATIVE,
    ),
}
LOOK_AROUND_CHECKS: dict[str, Check] = {
    "pans": NOT_EMPTY,
    "tilts": NOT_EMPTY,
    **dict.fromkeys(("wait_s", "settle_s", "tolerance", "still_speed"), NON_NEGATIVE),
}
CHECKS: dict[type, dict[str, Check]] = {
    ControlBasisConfig: {
        **dict.fromkeys(("alpha", "gamma", "epsilon", "min_accuracy"), UNIT),
        **dict.fromkeys(("dt", "svm_c"), POSITIVE),
        **dict.fromkeys(
            (
                "max_actions",
                "max_action_steps",
                "min_visits",
                "window",
                "samples_needed",
                "max_samples",
                "min_per_class",
            ),
            AT_LEAST_ONE,
        ),
        **dict.fromkeys(("entropy_threshold", "min_new"), NON_NEGATIVE),
    },
    IntrinsicReward: {"action_cost": NON_POSITIVE},
    PerceptionConfig: PERCEPTION_CHECKS,
    LookAroundConfig: LOOK_AROUND_CHECKS,
}


def config_from_mapping(table: Mapping[str, Any]) -> ControlBasisConfig:
    return parse_config(ControlBasisConfig, table, CHECKS)
