"""What the app knows of a session host's viewer, world and input queue: the parts a test or monitor reads
of an in-process `LiveSession` (`live.viewer.scene`, `.drag_targets`, `live.world.config`,
`len(live.inputs)`), and of the participant's panel (its instructions and controls' GUI ids; what it
shows): the scene, drag targets, configuration, instructions and ids sent once in the host's `Opened`.

They hold no thread, port or simulation: the host owns those. `client_count`, `panel` and the queue's
length follow the host's snapshots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class RemoteViewer:
    scene: Any  # server.viewer.scene_description.SceneDescription: what the viewer draws, its initial camera
    _clients: Callable[[], int]
    drag_targets: dict[str, tuple[str, int]] = field(default_factory=dict)  # body -> (scene node, instance)
    instructions: str = ""  # the panel's instructions, as the participant reads them
    control_ids: dict[str, str] = field(default_factory=dict)  # panel control role -> its viser GUI id
    _panel: Callable[[], dict[str, Any] | None] = lambda: None

    @property
    def client_count(self) -> int:
        """The viewer's clients, as the latest snapshot counted them."""
        return self._clients()

    @property
    def panel(self) -> dict[str, Any]:
        """The participant's panel as the latest snapshot had it: {"status": markdown, "shown": the roles of
        the controls visible} (server.hosts.host_views.panel); empty before the first or once closed."""
        return self._panel() or {}


@dataclass(frozen=True)
class RemoteWorld:
    config: Any  # sim.world.WorldConfig
    robot: str


@dataclass(frozen=True)
class RemoteInputs:
    _length: Callable[[], int]

    def __len__(self) -> int:
        """Inputs not yet applied: queued in the host, as its latest snapshot counted, and not yet sent to it."""
        return self._length()
