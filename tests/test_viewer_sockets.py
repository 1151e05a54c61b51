"""No socket the studio opens, other than the app's own port, serves a session without the app's checks.

`dyad serve` runs with a live session (its demo, and one more made through the API) and a review open;
every TCP socket listening in its processes (the app and its children, from /proc) is then tried as
another program on the machine would: an HTTP GET of its page and a plain websocket speaking viser.
Each must refuse (403) without the session's viewer key, which only the app's relay holds; the relay
still serves the participant through the app with their token. The viewer key's wrapping of viser's
server is checked on its own too, so that a viser upgrade that changes how it starts its server fails here.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import httpx
import pytest
import websockets
import websockets.asyncio.server
from test_cli import DYAD, bare_env, free_port
from waiting import wait_for
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.viewer.viewer_key import VIEWER_KEY_HEADER, installed, new_viewer_key
from studies.run.runner import run_protocol

TOKEN = "experimenter-token-for-the-socket-scan"
EXP = {"Authorization": f"Bearer {TOKEN}"}
VISER = "viser-v1.1.1"  # the subprotocol viser's client offers


# -- what listens ---------------------------------------------------------------------------------------
def process_tree(root: int) -> set[int]:
    """`root` and every process descended from it (from /proc/*/stat)."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parents[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    tree, grew = {root}, True
    while grew:
        more = {pid for pid, ppid in parents.items() if ppid in tree} - tree
        tree |= more
        grew = bool(more)
    return tree


def listening_ports(pids: set[int]) -> set[int]:
    """The TCP ports (IPv4 and IPv6) on which these processes hold a listening socket."""
    inodes: set[str] = set()
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # state LISTEN, one of theirs
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def serves_unchecked(port: int) -> str | None:
    """What the socket on `port` gave a client without the key (a page, a viser frame), or None if nothing."""
    try:
        r = httpx.get(f"http://127.0.0.1:{port}/", timeout=5.0)
        if r.status_code < 400 and r.content:
            return f"an HTTP page ({r.status_code}, {len(r.content)} bytes)"
    except httpx.HTTPError:
        pass  # not HTTP at all: serves no page
    try:
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[VISER], open_timeout=5) as ws:
            try:
                frame = ws.recv(timeout=2)
            except TimeoutError:
                return None
            return f"a websocket frame of {len(frame)} bytes"
    except InvalidStatus as exc:
        assert exc.response.status_code == 403, f"port {port} refused with {exc.response.status_code}"
        return None
    except (OSError, websockets.exceptions.WebSocketException):
        return None


# -- the studio -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("studio")
    data = tmp / "work" / "data"
    data.mkdir(parents=True)
    run_protocol("demo", 0, data, participants=1, progress=False)  # session 1, recorded: to review
    (tmp / "home").mkdir()
    port = free_port()
    env = bare_env(tmp / "home", DYAD_EXPERIMENTER_TOKEN=TOKEN, DYAD_VISER_PORT_START=str(free_port()))
    with open(tmp / "stdout.txt", "w") as out, open(tmp / "stderr.txt", "w") as err:
        proc = subprocess.Popen(
            [str(DYAD), "serve", "--port", str(port), "--data", "data"],
            cwd=tmp / "work",
            env=env,
            stdout=out,
            stderr=err,
        )
    base = f"http://127.0.0.1:{port}"

    def up() -> bool:
        assert proc.poll() is None, (tmp / "stderr.txt").read_text()
        try:
            return httpx.get(f"{base}/api/health", timeout=2).json()["live_sessions"] >= 1  # the demo session
        except httpx.TransportError:
            return False

    try:
        wait_for(up, 120, "dyad serve and its demo session", every=0.2)
        yield proc, port, base
    finally:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_no_socket_but_the_apps_serves_a_session_without_the_key(studio):
    proc, port, base = studio
    made = httpx.post(f"{base}/api/sessions", headers=EXP, json={"scenario": "katana_pick_place"}, timeout=60)
    assert made.status_code == 201, made.text
    session = made.json()
    review = httpx.get(f"{base}/review/1", headers=EXP, timeout=60)  # opens a review viewer
    assert review.status_code == 200
    ports = listening_ports(process_tree(proc.pid)) - {port}
    assert len(ports) >= 3, f"expected the two live viewers and the review's among {ports}"
    served = {p: what for p in sorted(ports) if (what := serves_unchecked(p)) is not None}
    assert not served, f"served without the viewer key: {served}"

    # The participant still reaches their session through the app's relay, with their token.
    url = base.replace("http", "ws") + f"/s/{session['id']}/ws?token={session['participant_token']}"
    with connect(url, subprotocols=[VISER], open_timeout=10) as ws:
        assert len(ws.recv(timeout=10)) > 0  # viser's first frames: the scene and the panels
    with pytest.raises(InvalidStatus) as refused:
        connect(base.replace("http", "ws") + f"/s/{session['id']}/ws?token=not-the-token-at-all", subprotocols=[VISER])
    assert refused.value.response.status_code in (401, 403)


# -- the key on one viewer (and viser's server start it wraps) -------------------------------------------
@pytest.fixture(scope="module")
def keyed_viewer():
    from server.viewer.scene_description import describe
    from server.viewer.scene_viewer import SceneViewer
    from sim.world import World, WorldConfig

    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 0)
    key = new_viewer_key()
    viewer = SceneViewer(describe(world), lambda event: None, port=0, viewer_key=key)
    yield viewer, key
    viewer.close()
    world.close()


def test_a_keyed_viewer_speaks_viser_only_to_a_handshake_with_its_key(keyed_viewer):
    viewer, key = keyed_viewer
    assert installed()  # viser's _infra starts its servers through the key check
    url = f"ws://127.0.0.1:{viewer.port}"
    assert httpx.get(f"http://127.0.0.1:{viewer.port}/").status_code == 403  # not even the client page
    for headers in ({}, {VIEWER_KEY_HEADER: "wrong"}, {VIEWER_KEY_HEADER: key[:-1]}, {"Origin": "http://evil.test"}):
        with pytest.raises(InvalidStatus) as refused:
            connect(url, subprotocols=[VISER], additional_headers=headers, open_timeout=5)
        assert refused.value.response.status_code == 403
    with connect(url, subprotocols=[VISER], additional_headers={VIEWER_KEY_HEADER: key}, open_timeout=5) as ws:
        assert len(ws.recv(timeout=10)) > 0
    page = httpx.get(f"http://127.0.0.1:{viewer.port}/", headers={VIEWER_KEY_HEADER: key})
    assert page.status_code == 200 and "<html" in page.text.lower()


def test_the_wrapping_is_viser_only_and_follows_its_server_start(keyed_viewer):
    import inspect

    from viser.infra import _infra

    # The websockets package everyone else uses (uvicorn, the relay) is untouched.
    assert websockets.asyncio.server.serve.__module__ == "websockets.asyncio.server"
    assert not hasattr(websockets.asyncio.server.serve, "__wrapped__")
    # viser still starts its server with `websockets.asyncio.server.serve(..., process_request=...)` through
    # its module's `websockets` name: the one call the key check wraps. An upgrade that changes it fails here.
    source = inspect.getsource(_infra.WebsockServer._background_worker)
    assert "websockets.asyncio.server.serve(" in source and "process_request=" in source
    assert _infra.websockets.asyncio.server.serve.__wrapped__ is websockets.asyncio.server.serve
