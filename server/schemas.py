"""The HTTP wire formats: pydantic models of requests and responses, one module (versioned by the API path).

Human inputs are a discriminated union on `kind`, mirroring `sim.inputs`; floats refuse NaN and
infinity (`allow_inf_nan=False`), so they never reach the physics. `to_input()` turns a validated model
into the sim's own dataclass.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool

from sim.inputs import Drag, Grab, HideCard, HumanInput, Presence, Press, Release, ShowCard

Finite = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6)]
Vec3 = tuple[Finite, Finite, Finite]
Name = Annotated[str, Field(min_length=1, max_length=64)]
Ident = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]  # Prolific ids are 24 hex digits
SESSION_ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
API_VERSION = "1"


class _Input(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GrabIn(_Input):
    """Take hold of `body` at `point` and pull it towards `target` (world frame, m)."""

    kind: Literal["grab"]
    body: Name
    point: Vec3
    target: Vec3

    def to_input(self) -> HumanInput:
        return Grab(self.body, self.point, self.target)


class DragIn(_Input):
    kind: Literal["drag"]
    target: Vec3

    def to_input(self) -> HumanInput:
        return Drag(self.target)


class ReleaseIn(_Input):
    kind: Literal["release"]

    def to_input(self) -> HumanInput:
        return Release()


class ShowCardIn(_Input):
    kind: Literal["show_card"]
    colour: Name = "white"

    def to_input(self) -> HumanInput:
        return ShowCard(self.colour)


class HideCardIn(_Input):
    kind: Literal["hide_card"]

    def to_input(self) -> HumanInput:
        return HideCard()


class PressIn(_Input):
    kind: Literal["press"]
    button: Name

    def to_input(self) -> HumanInput:
        return Press(self.button)


class PresenceIn(_Input):
    kind: Literal["presence"]
    present: StrictBool

    def to_input(self) -> HumanInput:
        return Presence(self.present)


InputIn = Annotated[
    GrabIn | DragIn | ReleaseIn | ShowCardIn | HideCardIn | PressIn | PresenceIn,
    Field(discriminator="kind"),
]


class InputAccepted(BaseModel):
    queued: bool
    kind: str


class SessionCreate(BaseModel):
    """Free play (a scenario) or a study session (one participant of a protocol, recorded)."""

    model_config = ConfigDict(extra="forbid")

    protocol: Name | None = None  # a study session: see GET /api/protocols
    participant: int = Field(0, ge=0, le=10_000)  # which of the protocol's participants (0 is P01)
    paced: StrictBool = False  # the participant starts each round with "Start the round" (protocols only)
    scenario: Name | None = None  # free play: default katana_pick_place; with a protocol: the protocol's
    seed: int | None = Field(None, ge=0, le=2**32 - 1)  # default: the protocol's seed, or 0 for free play
    person_present: StrictBool | None = None  # free play only; None: the scenario's default
    start: StrictBool = False  # start stepping at once


class SessionCreated(BaseModel):
    id: str
    scenario: str
    protocol: str | None = None
    participant: str | None = None  # the participant's code in the protocol (P01, ...)
    participant_token: str
    participant_url: str  # absolute, as seen by this request
    participant_path: str  # relative: /s/{id}?token=...
    status: dict[str, Any]


class ParticipantLink(BaseModel):
    id: str
    participant_token: str
    participant_url: str
    participant_path: str


class SessionStatus(BaseModel):
    id: str
    scenario: str
    seed: int
    protocol: str | None = None
    participant: str | None = None
    created_at: float  # unix time [s]
    status: dict[str, Any]


class ProtocolInfo(BaseModel):
    name: str
    version: str
    hash: str
    robot: str
    scenario: str
    learner: str
    seed: int
    participants: int
    description: str


class ReadyAccepted(BaseModel):
    started: bool  # False when no round was waiting for the participant


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    live_sessions: int


class Problem(BaseModel):
    detail: Any


# -- the study path (server/routes/study_path.py) ----------------------------------------------------
class ConsentIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    accept: Literal[True]
    version: str = Field(min_length=1, max_length=64)
    text_hash: str = Field(pattern=r"^[0-9a-f]{64}$")
    PROLIFIC_PID: Ident | None = None
    STUDY_ID: Ident | None = None
    SESSION_ID: Ident | None = None


class WithdrawIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    confirm: Literal[True]


AnswerValue = Annotated[str, Field(max_length=10_000)] | Finite | list[Annotated[str, Field(max_length=200)]] | None


class QuestionnaireIn(BaseModel):
    """A participant's answers to one questionnaire block (item id -> value); `final` submits the block."""

    model_config = ConfigDict(extra="forbid")
    answers: dict[Annotated[str, Field(max_length=64)], AnswerValue] = Field(max_length=500)
    final: StrictBool = False


# -- review (server/routes/review.py) -----------------------------------------------------------------
class AnnotationIn(BaseModel):
    reviewer: str = Field(min_length=1, max_length=64)
    kind: Literal["bookmark", "interval"]
    start_s: float = Field(ge=0, allow_inf_nan=False)
    end_s: float | None = Field(None, ge=0, allow_inf_nan=False)
    code: str | None = Field(None, max_length=64)
    note: str = Field("", max_length=2000)


# -- telemetry (server/routes/telemetry.py) -----------------------------------------------------------
_Ms = Annotated[float, Field(ge=0, le=3_600_000, allow_inf_nan=False)]  # at most an hour a report [ms]


class TelemetryIn(BaseModel):
    """One report of the participant's live page: counts and times since its previous report."""

    model_config = ConfigDict(extra="forbid")
    load: str = Field(pattern=r"^[0-9a-f]{16,64}$")  # this page load's random id
    seq: int = Field(ge=0, le=1_000_000)  # the load's report number
    interval_ms: _Ms
    inputs: int = Field(ge=0, le=1_000_000)
    idle_ms: _Ms
    hidden_ms: _Ms
    rtt_ms: list[Annotated[float, Field(ge=0, le=60_000, allow_inf_nan=False)]] = Field(
        default_factory=list, max_length=64
    )
    hidden: StrictBool = False


def clean_errors(errors) -> list[dict]:
    """Validation errors without the offending input or its context: never echo what was sent (a NaN
    in the echo cannot be encoded as JSON, which turned FastAPI's default 422 into a 500)."""
    return [
        {
            "loc": [p if isinstance(p, int | str) else str(p) for p in e.get("loc", ())],
            "msg": e.get("msg", ""),
            "type": e.get("type", ""),
        }
        for e in errors
    ]
