"""Chance per phase, from the protocol: the success rate a robot would reach if what it asks for were
picked at random, or None where an episode's success is not a pick among alternatives.

- The gestures learner's help stages (`stage` gaze, pointing or skeleton): the person hands over one of
  the objects on the table; picked at random, one of the phase's placed objects is the one the robot
  wanted (000 Fig. 7: "the expected success rate (0.25 for 4 objects) is used as the baseline").
- A phase judged by where a dropped can lands (`judge = "can_dropped"` with the expected `box`): one of
  the scenario's boxes (sim.scenarios.CAN_DROP_BOXES) by chance.
- Anything else has no chance level: a reach that touches or not (the gestures' arm_length stage), a
  grasp or not (the control basis, 001), a scripted learner, phases whose episodes are not judged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sim.scenarios import CAN_DROP_BOXES
from studies.errors import ProtocolError
from studies.protocols.protocol import Phase, Protocol, list_protocols, load_protocol

HELP_STAGES = ("gaze", "pointing", "skeleton")  # the person helps by handing over an object


@dataclass(frozen=True)
class Chance:
    level: float | None  # the success rate by chance; None: no chance level
    basis: str  # why that level, or why none

    def describe(self) -> str:
        return self.basis if self.level is None else f"{self.level:.3g}: {self.basis}"


NO_PROTOCOL = Chance(None, "no chance level: the study's protocol is not one the studio knows")


def protocol_of(source: Path, name: str, protocol_hash: str) -> Protocol | None:
    """The protocol a study ran, if its file is at hand with the same hash: the one its run folder kept
    (`protocols/<name>.toml`), or the registry's."""
    for path in (Path(source) / "protocols" / f"{name}.toml", list_protocols().get(name)):
        if path is None or not path.is_file():
            continue
        try:
            protocol = load_protocol(path)
        except ProtocolError:
            continue
        if protocol.hash == protocol_hash:
            return protocol
    return None


def phase_chance(protocol: Protocol, phase: Phase) -> Chance:
    params = phase.params
    if protocol.learner.kind == "prospective" and params.get("stage") in HELP_STAGES:
        n = len(phase.placements)
        if n >= 2:
            return Chance(1.0 / n, f"1 of the {n} objects on the table handed over at random (cf. 000 Fig. 7)")
        return Chance(None, "no chance level: only one object on the table")
    if params.get("judge") == "can_dropped" and params.get("box") is not None:
        n = len(CAN_DROP_BOXES)
        return Chance(1.0 / n, f"the can dropped into 1 of the {n} boxes at random")
    if protocol.learner.kind == "prospective" and params.get("stage") == "arm_length":
        return Chance(None, "no chance level: a reach touches the object or not, nothing is picked")
    if protocol.learner.kind == "control_basis":
        return Chance(None, "no chance level: a grasp succeeds or not, nothing is picked")
    return Chance(None, "no chance level: success here is not a pick among alternatives")


def chance_levels(protocol: Protocol | None) -> dict[str, Chance]:
    """Every phase's chance level, by phase name (empty without a protocol)."""
    if protocol is None:
        return {}
    return {phase.name: phase_chance(protocol, phase) for phase in protocol.phases}
