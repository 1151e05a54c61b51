"""Session: one participant's run of a protocol: world + learner + participant + recorder, tick by tick.

Live (browser) and headless runs share every line here except the clock and the participant source.
A tick (DESIGN §2): the participant's inputs, the learner's command, a world step, the learner's
update, the recording. Episodes begin with a world reset from the schedule and end when the learner
reports an outcome, or at the protocol's timeout, or when stopped; each end is written to the database,
flushed to the MCAP file and checkpointed (world state, learner state, cursor).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.learner import EpisodeInfo, EpisodeOutcome, Learner, ReportsEpisodeReward
from sim.errors import InvalidInputError
from sim.inputs import Grab, HideCard, Release
from sim.world import World
from studies.participants.participant import Participant, PersonView
from studies.protocols.schedule import ParticipantSchedule, ScheduledEpisode
from studies.run.checkpoint import Checkpoint
from studies.run.judges import make_judge
from studies.run.seeding import episode_rng
from studies.run.session_log import SessionLog


@dataclass
class EpisodeResult:
    phase: str
    index: int  # within the phase
    outcome: str
    reward: float
    success: bool | None
    started_at: float  # session time [s]
    duration: float  # simulated seconds
    data: dict[str, Any] = field(default_factory=dict)
    exploration: bool | None = None  # the phase's exploration (None where unknown)


class Session:
    def __init__(
        self,
        world: World,
        learner: Learner,
        participant: Participant,
        schedule: ParticipantSchedule,
        scenario: str,
        log: SessionLog,
        clock,
        seed: int,
        on_episode_end: Callable[[EpisodeResult, Checkpoint], None] | None = None,
        on_tick: Callable[[World, str], None] | None = None,
    ):
        self.world, self.learner, self.participant = world, learner, participant
        self.schedule, self.scenario, self.log, self.clock = schedule, scenario, log, clock
        self.seed = seed
        self.on_episode_end, self.on_tick = on_episode_end, on_tick
        self.cursor = 0  # the next episode of the schedule
        self.results: list[EpisodeResult] = []
        self.status = ""
        self.stop_requested = threading.Event()
        self.late_steps = 0
        self.dropped_inputs = 0
        self._obs = None  # the last observation: where a continuing episode picks up
        self.last_observation = None  # the latest step's (images included): for the live session's monitors

    def resume(self, cursor: int) -> None:
        """Go on from schedule episode `cursor` in the world as it now is (restored from a checkpoint): a
        continuing episode picks up from here, and the new recording gets the scene first."""
        self.cursor = cursor
        self._obs = self.world.observe()
        self.log.scene()

    @property
    def finished(self) -> bool:
        return self.cursor >= len(self.schedule.episodes)

    def run(self) -> list[EpisodeResult]:
        while not self.finished and not self.stop_requested.is_set():
            self.run_episode()
        t = self._obs.time if self._obs is not None else self.world.time
        self.log.end(t, "every episode ran" if self.finished else "stopped")
        return self.results

    def _episode_rng(self, index: int) -> np.random.Generator:
        return episode_rng(self.seed, self.schedule.index, index)

    def run_episode(self) -> EpisodeResult:
        ep: ScheduledEpisode = self.schedule.episodes[self.cursor]
        params = dict(ep.params)
        if params.get("continue_world") and self._obs is not None:
            obs = self._obs  # the interaction goes on in the same world (seed 002 is one long session)
            self.world.set_person_present(ep.person_present)
        else:
            if self._obs is not None:  # the world's clock restarts: place this episode after the last one
                self.log.offset += self._obs.time + self.world.config.control_dt
            placement_by = params.get("placement_by", "world")
            placement = {p.object: (p.x, p.y) for p in ep.placements} if placement_by == "world" else None
            obs = self.world.reset(self.scenario, self._episode_rng(self.cursor), placement, ep.person_present)
            if self._obs is None:
                self.log.scene()
        t_start = obs.time
        view = PersonView(self.world)
        judge = make_judge(params)
        judge.begin(self.world, params)
        self.log.event(obs.time, "episode_start", ep.phase, ep.index, exploration=ep.exploration)
        self.participant.begin_episode(ep, view)
        self.learner.begin_episode(EpisodeInfo(ep.phase, ep.index, ep.exploration, params), obs)
        self.clock.start(obs.time)
        done: EpisodeOutcome | None = None
        verdict: EpisodeOutcome | None = None
        verdict_at = 0.0
        reason = "learner"
        while done is None:
            if self.stop_requested.is_set():
                reason = "stopped"
                break
            if obs.time - t_start >= ep.timeout_s:
                reason = "timeout"
                break
            inputs = self._valid(self.participant.poll(view), obs.time)
            step = self.learner.act(obs)
            obs = self.last_observation = self.world.step(step.command, inputs)
            self.learner.update(obs)
            if inputs:
                self.log.inputs(obs.time, inputs)
            if step.decision is not None:
                self.log.decision(obs.time, step.decision)
            self.log.tick(obs)
            self.status = view.robot_status = step.status
            done = step.done
            if verdict is None:
                verdict = judge.verdict(self.world)
                verdict_at = obs.time
            elif obs.time - verdict_at >= judge.linger and self._person_idle():
                done = verdict  # after time for the person's reaction, and once their hands are free
            if self.on_tick is not None:
                self.on_tick(self.world, step.status)
            if self.clock.wait_until(obs.time) > 0.005:
                self.late_steps += 1
        by_learner = done is not None and done is step.done
        obs = self._let_go(obs)
        self._obs = obs
        if done is None:
            done = verdict or EpisodeOutcome(reason, 0.0, False if reason == "timeout" else None)
        if not by_learner and isinstance(self.learner, ReportsEpisodeReward):  # the judge or the clock ended it
            done = dataclasses.replace(done, reward=self.learner.episode_reward())
        self.learner.end_episode(done)
        self.participant.end_episode(done.outcome)
        start = self.log.offset + t_start
        result = EpisodeResult(
            ep.phase, ep.index, done.outcome, done.reward, done.success, start, obs.time - t_start, done.data
        )
        result.exploration = ep.exploration
        self.results.append(result)
        self.log.event(obs.time, "episode_end", ep.phase, ep.index, outcome=done.outcome, reward=done.reward)
        self.cursor += 1
        self.log.recorder.flush()
        checkpoint = Checkpoint(self.world.get_state(), self.learner.state_dict(), self.schedule.code, self.cursor)
        if self.on_episode_end is not None:
            self.on_episode_end(result, checkpoint)
        return result

    def _let_go(self, obs):
        """A round ends with the person's hands free: what they still hold is let go and the card lowered,
        in one more control step (the learner's last command holds), recorded as inputs the session gave
        (`by` "session": a re-simulation lets its own session give them again rather than replaying them).
        So nothing held carries into the next round of a continuing world, into the checkpoint a resumed
        session starts from, or past a release the person sent that never reached the world."""
        letting_go = ([Release()] if self.world.holding is not None else []) + (
            [HideCard()] if self.world.card_shown else []
        )
        if not letting_go:
            return obs
        obs = self.world.step(None, letting_go)
        self.log.inputs(obs.time, letting_go, by="session")
        self.log.tick(obs)
        return obs

    def _person_idle(self) -> bool:
        """Neither holding anything nor showing the card: an episode does not end mid-gesture."""
        return self.world.holding is None and not self.world.card_shown

    def _valid(self, inputs: list, t: float) -> list:
        """Inputs the world accepts; a bad one is logged and dropped, and the session goes on."""
        if not inputs:
            return inputs
        valid, grabbing = [], self.world.holding is not None
        for event in inputs:
            try:
                self.world.check_input(event, grabbing)
                valid.append(event)
                grabbing = (grabbing or isinstance(event, Grab)) and not isinstance(event, Release)
            except InvalidInputError as exc:
                self.dropped_inputs += 1
                self.log.warn(t, f"dropped input {event!r}: {exc}")
        return valid
