"""The learners a protocol can name, an explicit registry of factories: (protocol, rng) -> Learner."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from learning.learner import Learner
from learning.learner_config import LearnerConfigError
from learning.scripted import ScriptedLearner
from studies.errors import StudiesError

if TYPE_CHECKING:  # protocol validation reads LEARNERS: this module imports no protocol module back
    from studies.protocols.protocol import Protocol


def _scripted(protocol: Protocol, rng: np.random.Generator) -> Learner:
    return ScriptedLearner(**_scripted_config(protocol.learner.config))


def _cognitive_map(protocol: Protocol, rng: np.random.Generator) -> Learner:
    from learning.cognitive_map.learner import CognitiveMapLearner

    return CognitiveMapLearner(**_cognitive_map_config(protocol.learner.config), rng=rng)


def _control_basis(protocol: Protocol, rng: np.random.Generator) -> Learner:
    """Seed 001's learner on the robot's kinematics (pinocchio reads the robot's own MJCF from a file)."""
    import tempfile
    from pathlib import Path

    from learning.control_basis.learner import ControlBasisLearner
    from learning.kinematics import RobotKinematics
    from sim.robots import robot_mjcf

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{protocol.robot}.xml"
        path.write_text(robot_mjcf(protocol.robot))
        kinematics = RobotKinematics(str(path))
    return ControlBasisLearner(kinematics, rng, _control_basis_config(protocol.learner.config))


def _prospective(protocol: Protocol, rng: np.random.Generator) -> Learner:
    """Seed 000's learner: REACHGRAB repaired by prospective learning (gaze, pointing)."""
    from learning.gestures.learner import GestureLearner

    kinematics = _control_basis_kinematics(protocol)
    return GestureLearner(kinematics, rng, _prospective_config(protocol.learner.config))


def _control_basis_kinematics(protocol: Protocol):
    import tempfile
    from pathlib import Path

    from learning.kinematics import RobotKinematics
    from sim.robots import robot_mjcf

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{protocol.robot}.xml"
        path.write_text(robot_mjcf(protocol.robot))
        return RobotKinematics(str(path))


# Each kind's config parser, the one its factory uses: `[learner.config]` -> the learner's config, or
# learning.learner_config.LearnerConfigError naming the key path. Protocol validation calls it when a file
# is loaded, so it imports no kinematics or MuJoCo (the learners' modules are pure).
def _scripted_config(table: Mapping[str, Any]) -> Any:
    from learning.scripted import scripted_config_from_mapping

    return scripted_config_from_mapping(table)


def _cognitive_map_config(table: Mapping[str, Any]) -> Any:
    from learning.cognitive_map.learner import cognitive_map_config_from_mapping

    return cognitive_map_config_from_mapping(table)


def _control_basis_config(table: Mapping[str, Any]) -> Any:
    from learning.control_basis.config import config_from_mapping

    return config_from_mapping(table)


def _prospective_config(table: Mapping[str, Any]) -> Any:
    from learning.gestures.config import gesture_config_from_mapping

    return gesture_config_from_mapping(table)


LEARNERS: dict[str, Callable[[Protocol, np.random.Generator], Learner]] = {
    "scripted": _scripted,
    "cognitive_map": _cognitive_map,
    "control_basis": _control_basis,
    "prospective": _prospective,
}
LEARNER_CONFIGS: dict[str, Callable[[Mapping[str, Any]], Any]] = {
    "scripted": _scripted_config,
    "cognitive_map": _cognitive_map_config,
    "control_basis": _control_basis_config,
    "prospective": _prospective_config,
}


def make_learner(protocol: Protocol, rng: np.random.Generator) -> Learner:
    kind = protocol.learner.kind
    if kind not in LEARNERS:
        raise StudiesError(f"{protocol.name}: learner {kind!r} is not available; learners: {sorted(LEARNERS)}")
    try:
        return LEARNERS[kind](protocol, rng)
    except LearnerConfigError as e:  # a config changed after loading (an ablation's overrides)
        raise StudiesError(f"{protocol.name}: {e}") from e
