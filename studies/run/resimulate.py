"""Re-simulation: re-run a recorded session's human inputs through the world and the learner, from its seeds.

`resimulate(recording, out)` rebuilds what `dyad run` built for the session (protocol by name, checked
against the recorded hash; the participant's schedule from the seed; the learner from the same seeded
generator; the world from the protocol), replays the recorded inputs at the control step they were
applied in (`ReplayParticipant`), writes a new recording, and reports the divergence of the joint
states against the original: zero for a deterministic run. `learner_config` overrides keys of the
protocol's learner config, an offline ablation on the same inputs (its divergence measures the effect).

The inputs are replayed open loop, as the person gave them; a participant who reacted to the robot
would have reacted differently to an ablated learner, so an ablation answers "what would this learner
have done with these hands", not "what would the session have been".
"""

from __future__ import annotations

import json
import sys
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sim.inputs import HumanInput, input_from_dict
from studies.errors import StudiesError
from studies.recording import channels as ch
from studies.recording.reader import SessionReader

RESIM_FORMAT = 1


@dataclass
class ResimReport:
    recording: str
    out: str
    participant: str
    learner_config: dict[str, Any] = field(default_factory=dict)
    inputs_replayed: int = 0
    joint_samples: int = 0  # samples compared (same time in both recordings)
    joint_samples_missing: int = 0  # samples of the original with no counterpart in the re-run
    max_joint_divergence: float = 0.0  # [rad or m], over every joint and sample
    rms_joint_divergence: float = 0.0
    first_divergence_s: float | None = None  # session time of the first sample that differs
    outcomes_recorded: list[str] = field(default_factory=list)
    outcomes_resimulated: list[str] = field(default_factory=list)
    learner_carried_from: str | None = None  # the checkpoint the learner's state was loaded from

    @property
    def identical(self) -> bool:
        return (
            self.max_joint_divergence == 0.0
            and self.joint_samples_missing == 0
            and (self.outcomes_recorded == self.outcomes_resimulated)
        )

    def to_dict(self) -> dict[str, Any]:
        return {"resim_format": RESIM_FORMAT, **asdict(self), "identical": self.identical}


class ReplayParticipant:
    """Gives the recorded inputs back at the control step they were applied in, episode by episode.

    An input recorded at session time t was applied in the step whose observation time (plus the
    episode's offset) is t. Episode k holds the inputs from its recorded start to its recorded end
    inclusive: an episode that goes on in the same world starts at the time the last one ended, and an
    input at that instant (the release that let it end) belongs to the episode that ended.
    """

    def __init__(self, code: str, episodes: list[tuple[float, float]], inputs: list[tuple[float, HumanInput]],
                 dt: float):  # fmt: skip
        self.code, self.dt = code, dt
        self._episodes = episodes  # recorded (start, end) per episode; end is inf for a cut-off one
        self._queue: deque[tuple[float, HumanInput]] = deque(sorted(inputs, key=lambda x: x[0]))
        self._k = -1
        self._end = float("inf")
        self.replayed = 0

    def begin_episode(self, episode, view) -> None:
        self._k += 1
        if self._k >= len(self._episodes):
            self._queue.clear()
            return
        start, self._end = self._episodes[self._k]
        self._t0_recorded, self._t0_world = start, view.time
        while self._queue and self._queue[0][0] < start - 1e-9:
            self._queue.popleft()  # an earlier episode ended sooner in the re-run: its rest is moot

    def poll(self, view) -> list[HumanInput]:
        if not self._queue or self._k >= len(self._episodes):
            return []
        due = min(self._t0_recorded + (view.time + self.dt - self._t0_world) + self.dt / 2, self._end + 1e-9)
        out = []
        while self._queue and self._queue[0][0] <= due:
            out.append(self._queue.popleft()[1])
        self.replayed += len(out)
        return out

    def end_episode(self, outcome: str) -> None:
        pass


def _recorded(
    path: Path,
) -> tuple[dict[str, Any], list[tuple[float, float]], list[tuple[float, HumanInput]], list[str]]:
    """Metadata, (start, end) of each episode, the inputs (time, input) and the outcomes of a recording."""
    with SessionReader(path) as reader:
        meta = reader.metadata()
        starts, ends, outcomes, inputs = [], [], [], []
        for m in reader.messages([ch.TOPIC_STUDY_EVENTS, ch.TOPIC_HUMAN_INPUTS]):
            if m.topic == ch.TOPIC_HUMAN_INPUTS:
                if m.data.get("by"):
                    continue  # given by the session (a round's end lets go of the hand): its re-run gives them
                data = {k: v for k, v in m.data.items() if k not in ("participant", "wall_time")}
                inputs.append((m.t, input_from_dict(data)))
            elif m.data.get("event") == "episode_start":
                starts.append(m.t)
            elif m.data.get("event") == "episode_end":
                ends.append(m.t)
                outcomes.append(str(m.data.get("details", {}).get("outcome")))
    episodes = [(a, ends[k] if k < len(ends) else float("inf")) for k, a in enumerate(starts)]
    return meta, episodes, inputs, outcomes


def resimulate(
    recording: str | Path,
    out: str | Path,
    learner_config: dict[str, Any] | None = None,
    protocol_file: str | Path | None = None,
) -> ResimReport:
    """Re-run `recording`'s inputs, write the re-run to `out` (MCAP) and compare the two. The protocol is
    found by the name in the recording's metadata, or read from `protocol_file` (a studio's own
    `protocol_dir`, a file elsewhere); either way it must be the recorded one, name and hash."""
    import mujoco

    from sim.world import World
    from studies.protocols.protocol import LearnerSpec
    from studies.protocols.schedule import compile_schedule
    from studies.recording.writer import SessionRecorder
    from studies.run.clock import FastClock
    from studies.run.runner import resolve_protocol, world_config_for
    from studies.run.session import Session
    from studies.run.session_log import LogRates, SessionLog

    recording, out = Path(recording), Path(out)
    meta, episodes, inputs, outcomes = _recorded(recording)
    for key in ("protocol", "protocol_hash", "seed", "participant"):
        if key not in meta:
            raise StudiesError(f"{recording.name}: metadata lacks {key!r}; only sessions of a protocol re-simulate")
    if protocol_file is None:
        try:
            protocol = resolve_protocol(str(meta["protocol"]))
        except StudiesError as exc:
            elsewhere = "if it lives elsewhere (a studio's protocol_dir), pass its file (--protocol FILE.toml)"
            raise StudiesError(f"{exc}; {elsewhere}") from None
    else:
        if not Path(protocol_file).is_file() or Path(protocol_file).suffix != ".toml":
            raise StudiesError(f"no protocol file {protocol_file} (a .toml file)")
        protocol = resolve_protocol(str(protocol_file))
        if protocol.name != meta["protocol"]:
            raise StudiesError(
                f"{protocol_file} is protocol {protocol.name!r}; "
                f"{recording.name} was recorded with {meta['protocol']!r}"
            )
    if protocol.hash != meta["protocol_hash"]:
        raise StudiesError(
            f"protocol {protocol.name!r} changed since {recording.name} was recorded "
            f"(hash {protocol.hash[:12]}, recorded {str(meta['protocol_hash'])[:12]}): it cannot be re-run as it was"
        )
    seed = int(meta["seed"])
    plan = {p.code: p for p in compile_schedule(protocol, seed).participants}
    ps = plan.get(str(meta["participant"]))
    if ps is None:
        raise StudiesError(f"participant {meta['participant']!r} is not in {protocol.name}'s schedule for seed {seed}")
    overrides = dict(learner_config or {})
    if overrides:
        config = {**dict(protocol.learner.config), **overrides}
        protocol = replace(
            protocol, learner=LearnerSpec(protocol.learner.kind, protocol.learner.carry_across_participants, config)
        )
    learner, carried_from = _learner_for(protocol, seed, list(plan.values()), ps, recording.parent, str(meta["study"]))
    world = World(world_config_for(protocol))
    world.reset(protocol.scenario, 0)  # as `dyad run` does before its first session (the model hash)
    person = ReplayParticipant(ps.code, episodes, inputs, world.config.control_dt)
    model_hash = world.model_hash
    new_meta = {
        **meta,
        "mujoco_version": mujoco.__version__,
        "model_hash": model_hash,
        "resimulated_from": recording.name,
        "learner_config_overrides": json.dumps(overrides, sort_keys=True),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with SessionRecorder.open(out, new_meta, overwrite=True) as recorder:
            log = SessionLog(recorder, world, ps.code, protocol.learner.kind, LogRates())
            results = Session(world, learner, person, ps, protocol.scenario, log, FastClock(), seed).run()
    finally:
        world.close()
    report = ResimReport(str(recording), str(out), ps.code, overrides, person.replayed)
    report.learner_carried_from = carried_from
    report.outcomes_recorded = outcomes
    report.outcomes_resimulated = [r.outcome for r in results]
    _compare_joints(recording, out, report)
    return report


def _learner_for(protocol, seed: int, participants: list, ps, folder: Path, study: str):
    """The participant's learner as `dyad run` made it: fresh from the seeded generator of the participant
    that started its chain, and, when it carried over from earlier participants, loaded with the state the
    previous one left (their checkpoint, written at their last episode end). (learner, checkpoint or None).

    The generator's state is not in a checkpoint: a learner that draws random numbers restarts its draws,
    so a carried-over stochastic learner may diverge; a deterministic one reproduces."""
    from studies.run.checkpoint import Checkpoint
    from studies.run.learners import make_learner
    from studies.run.seeding import learner_rng

    position = next(i for i, p in enumerate(participants) if p.code == ps.code)
    start = next(p for p in reversed(participants[: position + 1]) if p.reset_learner or p is participants[0])
    learner = make_learner(protocol, learner_rng(seed, start.index))
    if start is ps:
        return learner, None
    previous = participants[position - 1]
    path = folder / "checkpoints" / f"{study}_{previous.code}.npz"
    if not path.is_file():
        raise StudiesError(
            f"{ps.code}'s learner carries over from {previous.code}: re-simulating needs {path}, the checkpoint "
            f"{previous.code}'s session left (or re-simulate from {start.code})"
        )
    learner.load_state_dict(Checkpoint.load(path).learner)
    return learner, str(path)


def _compare_joints(recording: Path, out: Path, report: ResimReport) -> None:
    from studies.review.timeline_index import TimelineIndex

    with TimelineIndex.open(recording) as a, TimelineIndex.open(out) as b:
        ta, qa = a.joint_states()
        tb, qb = b.joint_states()
    ka, kb = np.round(ta * 1e6).astype(np.int64), np.round(tb * 1e6).astype(np.int64)
    common, ia, ib = np.intersect1d(ka, kb, return_indices=True)
    report.joint_samples = len(common)
    report.joint_samples_missing = len(ka) - len(common)
    if len(common) and qa.shape[1:] == qb.shape[1:]:
        diff = np.abs(qa[ia] - qb[ib])
        report.max_joint_divergence = float(diff.max())
        report.rms_joint_divergence = float(np.sqrt(np.mean(diff**2)))
        bad = np.nonzero(diff.max(axis=1) > 0)[0]
        report.first_divergence_s = float(ta[ia][bad[0]]) if len(bad) else None


def resimulate_main(file: str, out: str, config: str | None, protocol: str | None = None) -> int:
    """`dyad resim FILE --out FILE [--config JSON] [--protocol FILE.toml]`: prints the report as JSON;
    exit 1 if it diverged."""
    overrides: dict[str, Any] = {}
    if config:
        text = Path(config).read_text() if config.endswith(".json") and Path(config).is_file() else config
        try:
            overrides = json.loads(text)
        except json.JSONDecodeError as exc:
            raise StudiesError(f"--config must be a JSON object or a .json file: {exc}") from exc
        if not isinstance(overrides, dict):
            raise StudiesError("--config must be a JSON object of learner config keys")
    if not Path(file).is_file():
        raise StudiesError(f"no such recording {file}")
    if Path(out).resolve() == Path(file).resolve():
        raise StudiesError(f"--out {out} is the recording itself; give the re-run a file of its own")
    report = resimulate(file, out, overrides, protocol)
    print(json.dumps(report.to_dict(), indent=2))
    if not overrides and not report.identical:
        print("dyad resim: the re-run diverged from the recording", file=sys.stderr)
        return 1
    return 0
