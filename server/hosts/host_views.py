"""What a session host reports of its session beyond `LiveSession.status()`, read on the host's side.

- `panel(viewer)`: the participant's panel as the viewer shows it: the status markdown and the roles of
  the controls shown (`SceneViewer.controls`: "ready" while a paced round waits, ...), in every snapshot.
- `learner_summary(live)`: the learner's `name` and what its `summary()` says it has learned so far (a
  few JSON-ready numbers: the cognitive map's states, transitions, goal, rewards, ...), in every
  snapshot; a learner without `summary()` gives its name alone, and a session with no learner yet None.
- `instructions(viewer)` and `control_ids(viewer)`: the panel's instructions and each control's viser
  GUI id, sent once in `Opened` (a test or monitor speaking viser's protocol through the relay uses them,
  as it uses `drag_targets`).

All plain values, sent as messages: nothing here assumes the app is on the host's machine.
"""

from __future__ import annotations

from typing import Any


def panel(viewer) -> dict[str, Any] | None:
    """{"status": the status panel's markdown, "shown": the roles of the controls visible}; None once the
    viewer has closed."""
    if viewer is None:
        return None
    shown = sorted(role for role, control in viewer.controls.items() if getattr(control, "visible", True))
    return {"status": viewer.status_text, "shown": shown}


def learner_summary(live) -> dict[str, Any] | None:
    """The running learner's {"name", **summary()}; None before the session has made its learner."""
    learner = live.learner
    if learner is None:
        return None
    summary = getattr(learner, "summary", None)
    return {"name": getattr(learner, "name", type(learner).__name__), **(summary() if callable(summary) else {})}


def instructions(viewer) -> str:
    return viewer.instructions if viewer is not None else ""


def control_ids(viewer) -> dict[str, str]:
    """Each panel control's viser GUI id, by role (what a GuiUpdateMessage names)."""
    if viewer is None:
        return {}
    ids = {}
    for role, control in viewer.controls.items():
        uuid = getattr(getattr(control, "_impl", None), "uuid", None)
        if uuid is not None:
            ids[role] = str(uuid)
    return ids
