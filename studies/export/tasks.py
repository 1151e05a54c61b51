"""A phase of the protocol as a task in words: LeRobot's `task` and BIDS's `trial_type` context."""

from __future__ import annotations

from functools import cache

from studies.protocols.protocol import Protocol, list_protocols, load_named

TASK_PARAMS = ("teacher", "can", "box", "object")  # the phase params that say what is to be done


@cache
def _protocol(name: str, protocol_hash: str) -> Protocol | None:
    """The shipped protocol of this name, if it is the one that ran (the same hash)."""
    if name not in list_protocols():
        return None
    protocol = load_named(name)
    return protocol if protocol.hash == protocol_hash else None


def task_text(protocol_name: str, protocol_hash: str, phase: str) -> str:
    """`<protocol>: <phase>`, with what the phase's params say when the protocol is a shipped one, e.g.
    `pick_and_place: demo_red (teacher demonstrate, can red_can, box box1)`."""
    text = f"{protocol_name}: {phase}"
    protocol = _protocol(protocol_name, protocol_hash)
    if protocol is None:
        return text
    for p in protocol.phases:
        if p.name == phase:
            said = [f"{k} {p.params[k]}" for k in TASK_PARAMS if k in p.params]
            return f"{text} ({', '.join(said)})" if said else text
    return text
