"""The session log's hand-encoded JSON (joint states, drags) reads back as the same values json would give."""

import json

import numpy as np

from sim.inputs import Drag, input_to_dict
from sim.world import World, WorldConfig
from studies.run.session_log import LogRates, SessionLog


class Capture:
    def __init__(self):
        self.messages = []

    def write_json_bytes(self, topic, t, data):
        self.messages.append((topic, json.loads(data)))

    def write_json(self, topic, t, payload):
        self.messages.append((topic, json.loads(json.dumps(payload))))

    def __getattr__(self, name):
        return lambda *a, **k: None


def test_fast_encoded_messages_equal_the_general_encoding():
    world = World(WorldConfig(render_cameras=False))
    world.reset("dexter_table", 0)
    rec = Capture()
    log = SessionLog(rec, world, "P07", "scripted", LogRates())
    obs = world.step({"head": [0.3, 0.2]})
    log.tick(obs)
    drag = Drag((0.1, -0.25, 1.0 / 3.0))
    log.inputs(obs.time, [drag])
    (topic, joints), (topic2, inp) = rec.messages
    assert topic == "/joint_states" and topic2 == "/human_inputs"
    assert joints["robot"] == "dexter" and len(joints["names"]) == len(joints["position"]) == 24  # actuated joints
    np.testing.assert_array_equal(joints["position"], np.concatenate(list(obs.joint_pos.values())))
    np.testing.assert_array_equal(joints["velocity"], np.concatenate(list(obs.joint_vel.values())))
    assert inp == {"participant": "P07", **input_to_dict(drag)} | {"target": list(drag.target)}


def test_joint_states_command_follows_the_servos_targets():
    world = World(WorldConfig(render_cameras=False))
    world.reset("dexter_table", 0)
    rec = Capture()
    log = SessionLog(rec, world, "P07", "scripted", LogRates(joint_hz=100.0))
    ctrl = np.concatenate([g.actuators for g in world.index.groups.values()])
    commands = []
    for head in ([0.3, 0.2], [0.3, 0.2], [-0.1, 0.4]):  # the command kept, then changed
        obs = world.step({"head": head})
        log.tick(obs)
        commands.append(world.data.ctrl[ctrl].copy())
    got = [m["command"] for topic, m in rec.messages if topic == "/joint_states"]
    assert len(got) == 3
    for sent, expected in zip(got, commands, strict=True):
        np.testing.assert_array_equal(sent, expected)
    assert got[1] == got[0] and got[2] != got[1]
