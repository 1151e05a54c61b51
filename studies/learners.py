"""The learners a protocol can name, an explicit registry of factories: (protocol, rng) -> Learner."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from learning.learner import Learner
from learning.scripted import ScriptedLearner
from studies.errors import StudiesError

if TYPE_CHECKING:  # protocol validation reads LEARNERS: this module imports no protocol module back
    from studies.protocols.protocol import Protocol


def _scripted(protocol: Protocol, rng: np.random.Generator) -> Learner:
    cfg = dict(protocol.learner.config)
    waypoints = cfg.pop("waypoints", None)
    if not waypoints:
        raise StudiesError(f"{protocol.name}: learner 'scripted' needs [[learner.config.waypoints]]")
    return ScriptedLearner([dict(w) for w in waypoints], **cfg)


def _cognitive_map(protocol: Protocol, rng: np.random.Generator) -> Learner:
    from learning.cognitive_map_learner import CognitiveMapLearner

    return CognitiveMapLearner(**dict(protocol.learner.config), rng=rng)


def _control_basis(protocol: Protocol, rng: np.random.Generator) -> Learner:
    """Seed 001's learner on the robot's kinematics (pinocchio reads the robot's own MJCF from a file)."""
    import tempfile
    from pathlib import Path

    from learning.control_basis_config import config_from_mapping
    from learning.control_basis_learner import ControlBasisLearner
    from learning.kinematics import RobotKinematics
    from sim.robots import robot_mjcf

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{protocol.robot}.xml"
        path.write_text(robot_mjcf(protocol.robot))
        kinematics = RobotKinematics(str(path))
    return ControlBasisLearner(kinematics, rng, config_from_mapping(protocol.learner.config))


def _prospective(protocol: Protocol, rng: np.random.Generator) -> Learner:
    """Seed 000's learner: REACHGRAB repaired by prospective learning (gaze, pointing)."""
    from learning.gesture_config import gesture_config_from_mapping
    from learning.gesture_learner import GestureLearner

    kinematics = _control_basis_kinematics(protocol)
    return GestureLearner(kinematics, rng, gesture_config_from_mapping(protocol.learner.config))


def _control_basis_kinematics(protocol: Protocol):
    import tempfile
    from pathlib import Path

    from learning.kinematics import RobotKinematics
    from sim.robots import robot_mjcf

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{protocol.robot}.xml"
        path.write_text(robot_mjcf(protocol.robot))
        return RobotKinematics(str(path))


LEARNERS: dict[str, Callable[[Protocol, np.random.Generator], Learner]] = {
    "scripted": _scripted,
    "cognitive_map": _cognitive_map,
    "control_basis": _control_basis,
    "prospective": _prospective,
}


def make_learner(protocol: Protocol, rng: np.random.Generator) -> Learner:
    kind = protocol.learner.kind
    if kind not in LEARNERS:
        raise StudiesError(f"{protocol.name}: learner {kind!r} is not available; learners: {sorted(LEARNERS)}")
    return LEARNERS[kind](protocol, rng)
