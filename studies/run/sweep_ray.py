"""The `ray` engine of a sweep: each seed a Ray task on any node with a free CPU, its folder shipped back.

A task (`num_cpus=1`, `max_retries`: a dead worker or node gets its seed run again elsewhere) runs
`run_protocol` in a node-local folder, `<tmp>/dyad-sweep-<key>/seed-<S>` (the same path on every node, so
a retry finds what a dead attempt on the same machine left and salvages it), writing its rows to the
sweep's database, which every node must reach. It returns the folder as the bytes of a tar; the driver
unpacks it into `DIR/seed-<S>` and points the seed's session rows (`sessions.mcap_path`) there.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shutil
import socket
import tarfile
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from studies.errors import StudiesError
from studies.run.recovery import recover_interrupted
from studies.run.sweep import SeedOutcome, seed_folder

POLL_S = 0.5  # [s] between progress updates while tasks run
CONNECT_TIMEOUT_S = 3.0  # [s] for the head's port to answer
ADDRESS_FORM = "HOST:PORT of a Ray head (what `ray start --head` prints), ray://HOST:PORT, or auto"


def check_ray(address: str | None) -> None:
    """Ray importable and, for a HOST:PORT address, a head listening there; else a StudiesError."""
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        raise StudiesError(f"--engine ray needs Ray ({exc}); install it: pip install ray==2.60.0") from exc
    if address is None or address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise StudiesError(f"--address must be {ADDRESS_FORM}, not {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise StudiesError(
            f"--address {address}: no Ray head answers there ({exc.strerror or exc}); start one with "
            "`ray start --head` and give the address it prints"
        ) from exc


def sweep_key(out: Path, database: str) -> str:
    """Names the sweep's node-local folders: the same sweep (folder and database) finds its own again."""
    return hashlib.sha256(f"{out}\n{database}".encode()).hexdigest()[:12]


def node_folder(key: str, seed: int) -> Path:
    return Path(tempfile.gettempdir()) / f"dyad-sweep-{key}" / f"seed-{seed}"


def run_seed_shipped(
    protocol_ref: str, protocol_file: tuple[str, bytes] | None, seed: int, key: str, database: str,
    participants: int | None,
) -> dict[str, Any]:  # fmt: skip
    """The task: one seed in a node-local folder; its summary, wall time [s], node, folder and the folder's tar."""
    import ray

    from studies.run.runner import run_protocol

    os.environ.setdefault("MUJOCO_GL", "egl")
    folder = node_folder(key, seed)
    if protocol_file is not None:  # a protocol file of the driver's machine: shipped as its bytes
        name, text = protocol_file
        protocol_ref = str(folder / "protocols" / name)  # beside the copy run_protocol keeps
        Path(protocol_ref).parent.mkdir(parents=True, exist_ok=True)
        Path(protocol_ref).write_bytes(text)
    t0 = time.monotonic()
    summary = run_protocol(protocol_ref, seed, folder, participants, progress=False, database=database)
    wall = time.monotonic() - t0
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        tar.add(folder, arcname=".")
    shutil.rmtree(folder, ignore_errors=True)
    with contextlib.suppress(OSError):  # the sweep's node-local folder, once no seed of it runs here
        folder.parent.rmdir()
    node = ray.get_runtime_context().get_node_id()
    return {"summary": summary, "wall_s": wall, "node": node, "folder": str(folder), "tar": buffer.getvalue()}


def unpack(tar_bytes: bytes, folder: Path) -> None:
    """A task's folder into `folder` (beside what an interrupted earlier attempt left there)."""
    folder.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(tar_bytes), mode="r") as tar:
        tar.extractall(folder, filter="data")


def move_recordings(db, old: str, new: Path) -> int:
    """Point the sessions recorded in folder `old` (on the node) at the same files in `new`; how many."""
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from studies.storage.models import StudySession

    moved = 0
    with Session(db.engine) as s, s.begin():
        for row in s.scalars(select(StudySession).where(StudySession.mcap_path.like(f"{old}/%"))):
            if Path(row.mcap_path).parent == Path(old):
                row.mcap_path = str(new / Path(row.mcap_path).name)
                moved += 1
    return moved


def run_ray(
    protocol_ref: str,
    seeds: list[int],
    out: Path,
    database: str,
    db,
    address: str | None,
    jobs: int | None,
    participants: int | None,
    max_retries: int,
    poll: Callable[[], None],
) -> Iterator[SeedOutcome]:
    """Run the seeds as Ray tasks on the cluster at `address` (a local Ray of `jobs` CPUs when None); `db`
    is the driver's connection to the sweep's database `database`."""
    import logging

    import ray

    path = Path(protocol_ref)
    shipped = (path.name, path.read_bytes()) if path.is_file() else None
    key = sweep_key(out, database)
    ours = not ray.is_initialized()
    try:
        for seed in seeds:  # a folder an interrupted local run left here: its sessions salvaged where the files are
            if seed_folder(out, seed).is_dir():
                recover_interrupted(db, seed_folder(out, seed))
        if ours:
            kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
            if address is None:
                kwargs.update(num_cpus=jobs or os.cpu_count(), include_dashboard=False)
            try:
                ray.init(address=address, **kwargs)
            except (ConnectionError, RuntimeError) as exc:
                raise StudiesError(f"--address {address}: cannot join the Ray cluster: {exc}") from exc
        task = ray.remote(num_cpus=1, max_retries=max_retries)(run_seed_shipped)
        refs = {task.remote(protocol_ref, shipped, s, key, database, participants): s for s in seeds}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
            poll()
            for ref in ready:
                seed = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # its own error, or its retries used up
                    yield SeedOutcome(seed, "failed", error=f"{type(exc).__name__}: {exc}".splitlines()[0])
                    continue
                unpack(result.pop("tar"), seed_folder(out, seed))
                move_recordings(db, result["folder"], seed_folder(out, seed).resolve())
                yield SeedOutcome(seed, "ran", result["summary"], result["wall_s"], node=result["node"])
    finally:
        if ours and ray.is_initialized():
            ray.shutdown()
