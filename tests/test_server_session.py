"""LiveSession, its input queue and the settings: the parts of a live session below HTTP."""

from __future__ import annotations

import stat
import time

import numpy as np
import pytest
from waiting import wait_for

from learning.hold_still import HoldStill
from server.errors import SessionStartError, SessionStateError
from server.live.input_queue import InputQueue
from server.live.session import LiveSession
from server.settings import Settings, experimenter_token
from sim.inputs import Drag, Grab, HideCard, Press, Release, ShowCard
from sim.world import World, WorldConfig


# -- the queue -----------------------------------------------------------------------------------------
def test_queue_drops_oldest_drags_first_and_never_a_press():
    q = InputQueue(maxsize=4)
    q.put(Grab("b", (0, 0, 0), (0, 0, 0)))
    for i in range(3):
        q.put(Drag((i, 0, 0)))
    assert q.put(Press("gripper"))  # full: the oldest drag makes room
    assert q.put(Drag((9, 0, 0)))  # full again: the next oldest drag goes
    assert q.dropped == 2
    taken = [q.take() for _ in range(5)]
    assert taken[0] == [Grab("b", (0, 0, 0), (0, 0, 0))]
    assert taken[1] == [Drag((2, 0, 0))]
    assert taken[2] == [Press("gripper")]
    assert taken[3] == [Drag((9, 0, 0))]
    assert taken[4] == []


def test_queue_refuses_non_drags_only_at_twice_its_size():
    q = InputQueue(maxsize=2)
    results = [q.put(ShowCard()) for _ in range(5)]
    assert results == [True, True, True, True, False]
    assert q.refused == 1 and q.dropped == 0 and len(q) == 4
    assert not q.put(Drag((0, 0, 0)))  # no drag to drop, so the new drag is the one dropped
    assert q.dropped == 1


def test_queue_coalesces_a_run_of_drags_into_the_last():
    q = InputQueue()
    for event in (Drag((1, 0, 0)), Drag((2, 0, 0)), Drag((3, 0, 0)), Release(), Drag((4, 0, 0))):
        q.put(event)
    assert q.take() == [Drag((3, 0, 0))]
    assert q.take() == [Release()]
    assert q.take() == [Drag((4, 0, 0))]
    assert q.coalesced == 2


# -- the session thread --------------------------------------------------------------------------------
def katana_world(render: bool = True):
    def make():
        w = World(WorldConfig(render_cameras=render))
        w.reset("katana_pick_place", 0)
        return w

    return make


@pytest.fixture
def live():
    s = LiveSession(katana_world(), name="test", viewer_port=0).open()
    yield s
    s.stop()
    assert s.state == "stopped"


def test_session_paces_to_real_time_and_pauses(live):
    assert live.state == "ready" and live.status()["sim_time"] == 0.0
    live.start()
    t0 = time.perf_counter()
    time.sleep(0.5)
    sim, wall = live.status()["sim_time"], time.perf_counter() - t0
    assert 0.6 * wall < sim < 1.1 * wall + 0.05, (sim, wall)
    live.pause()
    time.sleep(0.1)
    frozen = live.status()["sim_time"]
    time.sleep(0.2)
    assert live.status()["sim_time"] == frozen
    live.stop()
    with pytest.raises(SessionStateError, match="stopped"):
        live.start()


def test_bad_inputs_are_dropped_and_the_loop_goes_on(live):
    live.start()
    live.submit(Drag((0.3, 0.0, 1.0)))  # a drag without a grab: the world refuses it
    live.submit(Press("gripper"))
    wait_for(lambda: live.status()["inputs"]["applied"] >= 1)
    st = live.status()
    assert st["state"] == "running"
    assert st["inputs"]["rejected"] == 1 and "drag without a grab" in st["inputs"]["last_rejection"]
    assert st["inputs"]["applied"] == 1  # the press after it


def test_a_dragged_wrist_moves_and_stays(live):
    live.start()
    wait_for(lambda: "katana_link5" in live.body_positions())
    p0 = np.array(live.body_positions()["katana_link5"])
    q0 = np.array(live.status()["joint_pos"]["arm"])
    live.submit(Grab("katana_link5", tuple(p0), tuple(p0)))
    for i in range(1, 21):
        live.submit(Drag(tuple(p0 + np.array([0.0, 0.006 * i, -0.004 * i]))))
        time.sleep(0.03)
    time.sleep(0.3)
    live.submit(Release())
    wait_for(lambda: live.status()["held"] == [])
    q1 = np.array(live.status()["joint_pos"]["arm"])
    time.sleep(0.5)
    q2 = np.array(live.status()["joint_pos"]["arm"])
    assert np.abs(q1 - q0).max() > 0.1  # it moved
    assert np.abs(q2 - q1).max() < 0.02  # and holds where it was left


def test_the_card_shows_in_the_robots_camera(live):
    live.start()
    wait_for(lambda: live.last_observation is not None and "pickup_camera" in live.last_observation.images)
    before = _white(live.last_observation.images["pickup_camera"])
    live.submit(ShowCard())
    wait_for(lambda: _white(live.last_observation.images["pickup_camera"]) > 0.3)
    live.submit(HideCard())
    wait_for(lambda: _white(live.last_observation.images["pickup_camera"]) <= before + 0.01)


def _white(img: np.ndarray) -> float:
    return float((img.min(axis=2) > 200).mean())


def test_a_failing_world_factory_is_reported():
    def broken():
        raise RuntimeError("no such robot")

    s = LiveSession(broken, name="broken", viewer_port=0)
    with pytest.raises(SessionStartError, match="no such robot"):
        s.open()
    assert s.state == "failed"


def test_a_crashing_step_fails_the_session_not_the_process():
    class CrashingRobot(HoldStill):  # free play's robot, failing at its first step
        def act(self, frame):
            raise ZeroDivisionError("boom")

    s = LiveSession(katana_world(render=False), CrashingRobot, name="crash", viewer_port=0).open()
    s.start()
    wait_for(lambda: s.state == "failed")
    assert "boom" in s.status()["error"]
    s.stop()


# -- settings ------------------------------------------------------------------------------------------
def test_experimenter_token_is_generated_once_and_kept(tmp_path):
    s = Settings(data_dir=tmp_path)
    token, generated = experimenter_token(s)
    assert generated and len(token) >= 32
    assert stat.S_IMODE((tmp_path / "experimenter_token").stat().st_mode) == 0o600
    assert experimenter_token(Settings(data_dir=tmp_path)) == (token, False)
    assert experimenter_token(Settings(data_dir=tmp_path, experimenter_token="configured-token-xyz")) == (
        "configured-token-xyz",
        False,
    )


def test_settings_come_from_dyad_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("DYAD_PORT", "9001")
    monkeypatch.setenv("DYAD_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("DYAD_ALLOWED_ORIGINS", '["https://lab.example"]')
    s = Settings()
    assert s.port == 9001 and s.host == "127.0.0.1"
    assert s.allowed_origins == ["https://lab.example"]
    assert s.database_url == f"sqlite:///{tmp_path / 'dyad.db'}"
