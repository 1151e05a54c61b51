"""SessionRegistry: the app's live sessions by id, their participant tokens (hashed), and the limit on them.

A session is created with its world and viewer up but not stepping; the experimenter starts it. Each
holds a real-time simulation thread and a viser server on 127.0.0.1, so only `max_live_sessions` may be
stepping at once. Stopped sessions stay listed (their final status) until the app shuts down.

Two kinds: free play (a scenario; the robot holds still and only the person acts) and study sessions
(one participant of a protocol, run by `StudyLiveSession`, recorded and written to the database).
Protocols are looked up by name in the optional `protocol_dir` first, then among the built-in ones.

Where a session runs (`session_hosts`): "process", each in a session host of its own (`server.hosts`:
a child process built from a picklable spec, `SessionEntry.live` its app-side `HostedSession`; a host
killed or crashed fails that session alone, its recording salvaged at once), or "thread", in this
process (`LiveSession`; for tests that inject world or learner factories a child cannot receive), or
"ray", each host a Ray actor on a node of the cluster at `ray_address` asking for `session_cpus`
(`server.hosts.ray_host`; `ray_options`, further actor options for the next hosts, is a test's hook to
place one on a chosen node).
"""

from __future__ import annotations

import dataclasses
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from server.auth import new_participant_token, token_hash
from server.errors import InvalidRequestError, ServerError, SessionLimitError
from server.live.session import LiveSession
from sim.scenarios import get_scenario
from studies.run.study_records import StudyPlan, StudyRecords

MAX_KEPT = 200  # stopped sessions remembered for their status
SESSION_HOSTS = ("process", "thread", "ray")


class SessionNotFoundError(ServerError, KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


@dataclass
class SessionEntry:
    id: str
    scenario: str
    seed: int
    created_at: float
    live: LiveSession  # or a HostedSession (server.hosts), which offers the same interface
    token_hash: str
    protocol: str | None = None  # study sessions: the protocol and the participant's code
    participant: str | None = None


def default_world_factory(scenario: str, seed: int, person_present: bool | None) -> Callable[[], object]:
    def make():
        from sim.world import World, WorldConfig

        world = World(WorldConfig())
        world.reset(scenario, seed, person_present=person_present)
        return world

    return make


class SessionRegistry:
    def __init__(
        self,
        max_live: int = 4,
        viewer_port_start: int = 8100,
        queue_size: int = 256,
        world_factory: Callable[[str, int, bool | None], Callable[[], object]] = default_world_factory,
        learner_factory: Callable[[], object] | None = None,
        records: StudyRecords | None = None,
        protocol_dir: str | Path | None = None,
        session_hosts: str = "thread",
        ray_address: str | None = None,
        session_cpus: float = 0.11,
    ):
        if session_hosts not in SESSION_HOSTS:
            raise ValueError(f"session_hosts must be one of {list(SESSION_HOSTS)}, not {session_hosts!r}")
        if session_hosts != "thread" and (world_factory is not default_world_factory or learner_factory):
            raise ValueError("injected world or learner factories run in this process: use session_hosts='thread'")
        self.session_hosts = session_hosts
        self.session_cpus = session_cpus
        self.ray_options: dict = {}  # further options of the next Ray hosts' actors (resources, scheduling)
        self._ray_ours = False
        if session_hosts == "ray":  # RayEngineError (what to give) when no cluster answers there
            from server.hosts.ray_host import connect_ray

            self._ray_ours = connect_ray(ray_address)
        self.max_live = max_live
        self.viewer_port_start = viewer_port_start
        self.queue_size = queue_size
        self.records = records
        self.protocol_dir = Path(protocol_dir) if protocol_dir is not None else None
        self._world_factory = world_factory
        self._learner_factory = learner_factory  # free play's robot (default: it holds still)
        self._entries: dict[str, SessionEntry] = {}
        self._by_token: dict[str, str] = {}
        self._opening = 0
        self._lock = threading.Lock()

    def create(
        self,
        scenario: str | None = None,
        seed: int | None = None,
        person_present: bool | None = None,
        *,
        protocol: str | None = None,
        participant: int = 0,
        paced: bool = False,
        plan_options: dict | None = None,
    ) -> tuple[SessionEntry, str]:
        """Open a new session (world and viewer up, not stepping); returns it and its participant token.

        With `protocol`: participant `participant` (0 is P01) of the protocol compiled with `seed` (default:
        the protocol's); else free play in `scenario` (default katana_pick_place) with `seed` (default 0).
        `plan_options` sets further fields of the study's `StudyPlan` (see studies/run/study_records.py); without
        a `participant_id` there (one who joined through a study link), the session is the experimenter's
        own: a pilot of that slot, with a participant row of its own.
        """
        plan = None
        if protocol is not None:
            plan = self.plan(protocol, seed, participant, paced)
            if plan_options:  # a participant who joined through a study link: their row, checkpoint, pages
                plan = dataclasses.replace(plan, **plan_options)
            if scenario is not None and scenario != plan.protocol.scenario:
                raise InvalidRequestError(
                    f"protocol {protocol!r} runs scenario {plan.protocol.scenario!r}, not {scenario!r}; "
                    "leave scenario out"
                )
            if person_present is not None:
                raise InvalidRequestError(
                    "the protocol's phases say when the person is present; leave person_present out"
                )
            scenario, seed = plan.protocol.scenario, plan.seed
        else:
            scenario, seed = scenario or "katana_pick_place", 0 if seed is None else seed
            if paced:
                raise InvalidRequestError("only protocol sessions have rounds to pace; give a protocol")
            get_scenario(scenario)  # UnknownScenarioError (naming the scenarios) before anything starts
        with self._lock:
            alive = sum(e.live.stepping for e in self._entries.values()) + self._opening
            if alive >= self.max_live:
                raise SessionLimitError(f"{alive} live sessions already (at most {self.max_live}); stop one first")
            self._opening += 1
        try:
            session_id = secrets.token_hex(6)
            from server.viewer.viewer_key import new_viewer_key

            options = dict(
                name=session_id, viewer_port=self.viewer_port_start, queue_size=self.queue_size,
                viewer_key=new_viewer_key(),  # only the relay has it: the viewer's port serves no one else
            )  # fmt: skip
            if self.session_hosts != "thread":
                live = self._open_host(session_id, scenario, seed, person_present, plan, options["viewer_key"])
            elif plan is not None:
                from server.live.study_session import StudyLiveSession

                live = StudyLiveSession(plan, self._records(), **options).open()
            else:
                world_factory = self._world_factory(scenario, seed, person_present)
                live = LiveSession(world_factory, self._learner_factory, **options).open()
        finally:
            with self._lock:
                self._opening -= 1
        token = new_participant_token()
        entry = SessionEntry(
            session_id, scenario, seed, time.time(), live, token_hash(token),
            protocol=plan.protocol.name if plan else None, participant=plan.schedule.code if plan else None,
        )  # fmt: skip
        with self._lock:
            self._entries[session_id] = entry
            self._by_token[entry.token_hash] = session_id
            self._forget_old()
        return entry, token

    def _open_host(
        self, session_id: str, scenario: str, seed: int, person_present: bool | None, plan, viewer_key: str | None
    ):
        """A session host for the session (server/hosts/): its spec, its process started and opened."""
        from server.hosts.hosted_session import HostedSession
        from server.hosts.messages import HostSpec

        study = {}
        if plan is not None:
            records = self._records()
            _ = records.db  # opened here first: its crash recovery must run before any host has a session running
            records.ensure_study(plan)  # here, under the app's lock: hosts opening at once find one study row
            study = dict(plan=plan, data_dir=str(records.data_dir), database_url=records.database_url)
            if self.session_hosts == "ray":  # a Ray worker's folder is not ours: the paths absolute
                from studies.run.sweep import absolute_database

                study.update(
                    data_dir=str(records.data_dir.resolve()), database_url=absolute_database(records.database_url)
                )
        spec = HostSpec(
            session_id, "study" if plan is not None else "free_play", scenario, seed, person_present,
            viewer_port=self.viewer_port_start, viewer_key=viewer_key, queue_size=self.queue_size, **study,
        )  # fmt: skip
        transport = None
        if self.session_hosts == "ray":
            from server.hosts.ray_host import RayTransport

            transport = RayTransport(self.session_cpus, self.ray_options)
        return HostedSession(spec, on_death=self._host_died, transport=transport).open()

    def _host_died(self, live) -> None:
        """A host ended without stopping (killed, crashed): salvage its session's recording now."""
        if live.record is not None and self.records is not None:
            from server.hosts.host_recovery import recover_session

            recover_session(self.records, live.record.session_id)
            live.record.status = self.records.db.get_session(live.record.session_id).status

    # -- protocols ------------------------------------------------------------------------------------
    def protocols(self) -> dict[str, Path]:
        """Protocol name -> file: the built-in ones, and those of `protocol_dir` (which win a clash)."""
        from studies.protocols.protocol import list_protocols

        found = dict(list_protocols())
        if self.protocol_dir is not None and self.protocol_dir.is_dir():
            found.update(list_protocols(self.protocol_dir))
        return found

    def plan(self, protocol: str, seed: int | None, participant: int, paced: bool = False) -> StudyPlan:
        """Load and compile a protocol for one live participant; InvalidRequestError naming what is valid."""
        from studies.protocols.protocol import load_protocol
        from studies.protocols.schedule import compile_schedule
        from studies.run.learners import LEARNERS

        files = self.protocols()
        if protocol not in files:
            raise InvalidRequestError(f"unknown protocol {protocol!r}; protocols: {sorted(files)}")
        p = load_protocol(files[protocol])  # ProtocolError: the file is invalid (names the key)
        if p.learner.kind not in LEARNERS:
            raise InvalidRequestError(
                f"protocol {protocol!r} needs learner {p.learner.kind!r}, which this studio lacks; "
                f"learners: {sorted(LEARNERS)}"
            )
        schedule = compile_schedule(p, p.seed if seed is None else seed)
        n = len(schedule.participants)
        if not 0 <= participant < n:
            raise InvalidRequestError(f"protocol {protocol!r} has {n} participants: participant must be 0..{n - 1}")
        ps = schedule.participants[participant]
        if not ps.episodes:
            raise InvalidRequestError(f"participant {ps.code} ({ps.role}) of {protocol!r} has no episodes")
        return StudyPlan(p, schedule.seed, ps, paced)

    def _records(self) -> StudyRecords:
        if self.records is None:
            raise InvalidRequestError("this studio has no data folder for study sessions (records)")
        return self.records

    def get(self, session_id: str) -> SessionEntry:
        entry = self._entries.get(session_id)
        if entry is None:
            raise SessionNotFoundError(f"no session {session_id!r}")
        return entry

    def session_of_token(self, hashed: str) -> str | None:
        return self._by_token.get(hashed)

    def new_token(self, session_id: str) -> str:
        """A fresh participant token for the session; the old link stops working."""
        entry = self.get(session_id)
        token = new_participant_token()
        with self._lock:
            self._by_token.pop(entry.token_hash, None)
            entry.token_hash = token_hash(token)
            self._by_token[entry.token_hash] = session_id
        return token

    def forget(self, session_id: str) -> None:
        """Drop a stopped session from the list (a withdrawn participant's: nothing of theirs is kept)."""
        with self._lock:
            entry = self._entries.get(session_id)
            if entry is not None and not entry.live.alive:
                del self._entries[session_id]
                self._by_token.pop(entry.token_hash, None)

    def list(self) -> list[SessionEntry]:
        return sorted(self._entries.values(), key=lambda e: e.created_at)

    @property
    def live_count(self) -> int:
        return sum(e.live.stepping for e in list(self._entries.values()))  # a copy: other threads add and remove

    def close_all(self) -> None:
        """Stop every session, side by side (each host closes its own recording)."""
        stops = [threading.Thread(target=e.live.stop, daemon=True) for e in list(self._entries.values())]
        for t in stops:
            t.start()
        for t in stops:
            t.join(15)
        if self.records is not None:
            self.records.close()
        if self._ray_ours:
            import ray

            ray.shutdown()
            self._ray_ours = False

    def _forget_old(self) -> None:
        stopped = [e for e in self.list() if not e.live.alive]
        for e in stopped[: max(0, len(stopped) - MAX_KEPT)]:
            del self._entries[e.id]
            self._by_token.pop(e.token_hash, None)
