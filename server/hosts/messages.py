"""The wire between the app and a session host: every message a frozen dataclass, in one module.

A host is built from a `HostSpec` (picklable: names, numbers, a compiled `StudyPlan`, paths and a
database URL, nothing that holds a thread, port or file). In: controls, inputs and notes, each numbered
(`seq`). Out: `Opened` (or `OpenFailed`) once, then a `Snapshot` pushed several times a second and at
once after each control (the session's status, its bodies' poses, the participant's panel as shown and
the learner's summary), and `Closed` when the host ends. Nothing of the app's waits for an answer: it
reads the latest snapshot; only a test's or monitor's `Observe` is answered (`Observed`, the robot's
senses with their images, too large to push). The spec names where the host's viewer is reached
(`Opened.viewer_host`), not assumed to be the app's machine, so a host may run elsewhere (issue 17).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from sim.input_rules import InputRules
from sim.inputs import HumanInput
from studies.run.study_records import SessionRecord, StudyPlan

WIRE_VERSION = 1
CONTROLS = ("start", "pause", "resume", "stop", "ready")


@dataclass(frozen=True)
class HostSpec:
    """What a host builds: free play in `scenario` (seed, person present), or a study session of `plan`
    writing its rows to `database_url` and its files under `data_dir`."""

    name: str  # the live session's id
    kind: Literal["free_play", "study"]
    scenario: str
    seed: int
    person_present: bool | None = None
    plan: StudyPlan | None = None
    data_dir: str | None = None
    database_url: str | None = None
    viewer_host: str = "127.0.0.1"  # where the app reaches the host's viewer (a local host's binds 127.0.0.1)
    viewer_bind: str = "127.0.0.1"  # the interface the viewer listens on (a Ray node's host: 0.0.0.0)
    viewer_port: int = 8100  # the first port tried (viser takes the next free one; 0: any)
    viewer_key: str | None = None  # the secret the relay presents to the viewer (server/viewer/viewer_key.py)
    queue_size: int = 256
    snapshot_hz: float = 10.0  # a status at most 0.1 s old; 20 Hz cost a session ~3.5 ms of CPU a second more
    version: int = WIRE_VERSION

    def __post_init__(self):
        if self.kind == "study" and (self.plan is None or not self.data_dir or not self.database_url):
            raise ValueError("a study host needs a plan, a data folder and a database URL")
        if self.kind not in ("free_play", "study"):
            raise ValueError(f"unknown host kind {self.kind!r}; kinds: ['free_play', 'study']")


# -- app -> host ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Control:
    seq: int
    action: str  # one of CONTROLS

    def __post_init__(self):
        if self.action not in CONTROLS:
            raise ValueError(f"unknown control {self.action!r}; controls: {list(CONTROLS)}")


@dataclass(frozen=True)
class Submit:
    seq: int
    event: HumanInput


@dataclass(frozen=True)
class Observe:
    """Ask for the robot's latest observation (images included): for tests and monitors."""

    seq: int


@dataclass(frozen=True)
class Note:
    """A telemetry report of the participant's page, for the host's recording."""

    seq: int
    report: dict[str, Any]


# -- host -> app ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Opened:
    pid: int
    viewer_host: str
    viewer_port: int | None
    viewer_key: str | None
    robot: str
    rules: InputRules
    record: SessionRecord | None  # a study session's rows and files
    scene: Any = None  # the viewer's SceneDescription (what it draws, its initial camera)
    world_config: Any = None  # the world's WorldConfig
    drag_targets: dict[str, tuple[str, int]] | None = None  # body -> the viewer's (scene node, instance) of it
    instructions: str = ""  # the panel's instructions, as the participant reads them
    control_ids: dict[str, str] | None = None  # panel control role -> its viser GUI id (host_views.control_ids)


@dataclass(frozen=True)
class OpenFailed:
    error: str


@dataclass(frozen=True)
class Snapshot:
    acked: int  # the last control `seq` the host has applied
    at: float  # host time.time() when taken
    status: dict[str, Any]  # LiveSession.status()
    body_positions: dict[str, list[float]] = field(default_factory=dict)
    control_error: str | None = None  # the last control the session refused (SessionStateError)
    panel: dict[str, Any] | None = None  # the participant's panel as shown (host_views.panel)
    learner: dict[str, Any] | None = None  # the learner's name and summary() (host_views.learner_summary)


@dataclass(frozen=True)
class Observed:
    seq: int  # the Observe answered
    observation: Any  # sim.observation.Observation, or None before the first step


@dataclass(frozen=True)
class Closed:
    pass
