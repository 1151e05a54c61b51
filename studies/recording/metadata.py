"""What a session's recording says about itself (its MCAP metadata), written once for both paths: a
headless run (`studies.run.runner`) and a live study session (`studies.run.study_records`)."""

from __future__ import annotations

from typing import Any

import mujoco

from studies.protocols.protocol import Protocol
from studies.protocols.schedule import ParticipantSchedule
from studies.recording.channels import RECORDING_FORMAT_VERSION


def recording_metadata(
    protocol: Protocol,
    seed: int,
    schedule: ParticipantSchedule,
    *,
    study: str,
    session_id: int,
    model: str,
    role: str | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The metadata of one session's recording. `model` is `world.model_hash` of the world reset to the
    protocol's scenario; `role` overrides the schedule's (a live pilot); `extra` adds keys (a live
    session's `mode` and `live_session`)."""
    return {
        "format_version": RECORDING_FORMAT_VERSION,
        "session_id": str(session_id),
        **extra,
        "study": study,
        "participant": schedule.code,  # the schedule's code (a re-simulation finds the schedule by it)
        "role": role or schedule.role,
        "condition": schedule.group or "",
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "protocol_hash": protocol.hash,
        "seed": seed,
        "scenario": protocol.scenario,
        "learner": protocol.learner.kind,
        "mujoco_version": mujoco.__version__,
        "model_hash": model,
    }
