"""Server settings: typed, with defaults, from `DYAD_*` environment variables (pydantic-settings).

`get_settings()` is the one place the app reads them; tests pass their own `Settings` to `create_app`
or override `get_settings`. The experimenter token, when not configured, is generated on first start
and kept in the data folder so that it survives restarts.
"""

from __future__ import annotations

import os
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from studies.storage.private_files import private_dir

TOKEN_FILE = "experimenter_token"
TOKEN_BYTES = 32  # 256 bits from `secrets`
# What one live study session costs, measured (benchmarks/bench_session_cost.py, docs/benchmarks.md
# "Session cost": pick_and_place with its learner, cameras, recording and a relayed viewer): of a core.
# 0.077 under load average 14 since frames send only what moved (0.11-0.12 before).
SESSION_CORE_FRACTION = 0.08
CPU_HEADROOM = 0.7  # of each core, for the app, the relays and what else the machine runs


def default_max_live_sessions(cpus: int | None = None) -> int:
    """floor(cores × CPU_HEADROOM / SESSION_CORE_FRACTION), within 1..64: the sessions the cores hold on time."""
    if cpus is None:
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(64, int(cpus * CPU_HEADROOM / SESSION_CORE_FRACTION)))


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DYAD_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Path("data")
    database_url: str | None = None  # default: sqlite:///<data_dir>/dyad.db
    experimenter_token: SecretStr | None = None
    # Origins (scheme://host[:port]) whose pages may open the viewer websocket, besides the app's own host.
    allowed_origins: list[str] = Field(default_factory=list)
    public_url: str | None = None  # how participants reach the app (for printed links), e.g. https://lab.example
    viser_port_start: int = Field(8100, ge=0, le=65535)  # each live session's viser server takes the next free port
    # A session steps a world in real time on a shared CPU: by default as many as the cores hold
    # (`default_max_live_sessions`, docs/benchmarks.md "Session cost").
    max_live_sessions: int = Field(4, ge=1, le=64)
    unstarted_timeout_s: float = Field(600.0, gt=0)  # a session created but not started this long is stopped
    connection_messages_per_s: int = Field(240, ge=1, le=100_000)  # from one websocket (inputs, viewer relay)
    input_queue_size: int = Field(256, ge=8, le=100_000)
    # Where each live session runs: "process", a session host of its own (a crash or kill -9 fails that
    # session alone); "thread", in the app's process (docs/studies.md "Session hosts").
    # "ray": each a Ray actor on a node of the cluster at `ray_address` (None: a local Ray the app starts),
    # asking for `session_cpus` of a CPU (docs/cluster.md "Live sessions on a cluster").
    session_hosts: Literal["process", "thread", "ray"] = "process"
    ray_address: str | None = None
    session_cpus: float = Field(SESSION_CORE_FRACTION, gt=0, le=64)
    # A folder of the lab's own protocol files (*.toml), offered besides the built-in ones (and winning a clash).
    protocol_dir: Path | None = None
    # Participants who join through a study link /study/{protocol}/join (docs/studies.md):
    open_studies: list[str] | None = None  # the protocols open to study links; None: every protocol offered
    slot_timeout_s: float = Field(1800.0, gt=0)  # a slot whose participant has not been seen this long is reclaimed
    study_requests_per_minute: int = Field(120, ge=1, le=100_000)  # from one client address, on the study pages
    # Telemetry from the participant's live page (docs/studies.md "Telemetry"): reports and pings a minute
    # per session, and the thresholds the dashboard and the report flag a participant at (None: no flag).
    telemetry_reports_per_minute: int = Field(60, ge=1, le=10_000)
    telemetry_pings_per_minute: int = Field(120, ge=1, le=10_000)
    telemetry_rtt_p95_ms: float | None = Field(300.0, gt=0)
    telemetry_hidden_fraction: float | None = Field(0.2, ge=0, le=1)
    telemetry_min_fps: float | None = Field(10.0, ge=0)
    telemetry_idle_fraction: float | None = Field(0.5, ge=0, le=1)
    telemetry_min_inputs: int | None = Field(1, ge=0)

    @model_validator(mode="after")
    def _default_max_live_sessions(self) -> Settings:
        if "max_live_sessions" not in self.model_fields_set:
            # Sessions that are threads of the app's process share one interpreter lock: one core.
            cores = 1 if getattr(self, "session_hosts", "process") == "thread" else None
            self.max_live_sessions = default_max_live_sessions(cores)
        return self

    @model_validator(mode="after")
    def _default_database(self) -> Settings:
        if self.database_url is None:
            self.database_url = f"sqlite:///{self.data_dir / 'dyad.db'}"
        return self


@lru_cache
def get_settings() -> Settings:
    return Settings()


def experimenter_token(settings: Settings) -> tuple[str, bool]:
    """The experimenter token and whether it was generated just now.

    Configured (`DYAD_EXPERIMENTER_TOKEN`) wins; else the one stored in `<data_dir>/experimenter_token`;
    else a new one is generated, stored there (mode 0600) and reported as new so the caller prints it once.
    """
    if settings.experimenter_token is not None and settings.experimenter_token.get_secret_value():
        return settings.experimenter_token.get_secret_value(), False
    path = settings.data_dir / TOKEN_FILE
    if path.exists():
        token = path.read_text().strip()
        if token:
            return token, False
    private_dir(settings.data_dir)
    token = secrets.token_urlsafe(TOKEN_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token, True
