"""The viewer's scene against MuJoCo's own geom poses, and its viser events turned into human inputs."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from server.viewer.scene_batches import BatchPoser, batch_geoms, quat_multiply, quat_rotate, stack_poses
from server.viewer.scene_description import describe
from server.viewer.scene_viewer import SceneViewer
from sim.inputs import Drag, Grab, Presence, Release, ShowCard
from sim.scenarios import SCENARIOS
from sim.world import World, WorldConfig


def test_quaternion_helpers_match_mujoco():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=4), rng.normal(size=4)
        a, b, v = a / np.linalg.norm(a), b / np.linalg.norm(b), rng.normal(size=3)
        ab, av = np.zeros(4), np.zeros(3)
        mujoco.mju_mulQuat(ab, a, b)
        mujoco.mju_rotVecQuat(av, v, a)
        assert np.allclose(quat_multiply(a, b), ab) and np.allclose(quat_rotate(a, v), av)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_instances_sit_where_mujoco_puts_the_geoms(world, scenario):
    world.reset(scenario, 0, person_present=True)
    for _ in range(30):  # a moved, non-trivial configuration
        world.step({g: np.full(n, 0.2) for g, n in world.groups.items() if g.endswith("arm")})
    m, d = world.model, world.data
    names, body_pos, body_quat = stack_poses(world.poses())
    expected = {"sphere": [], "box": [], "cylinder": []}
    for g in range(m.ngeom):
        kind = int(m.geom_type[g])
        pos, quat = d.geom_xpos[g].copy(), np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            expected["cylinder"].append((pos, quat))
            axis, h = d.geom_xmat[g].reshape(3, 3)[:, 2], m.geom_size[g][1]
            expected["sphere"] += [(pos + h * axis, quat), (pos - h * axis, quat)]
        elif kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            expected["sphere"].append((pos, quat))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            expected["box"].append((pos, quat))
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            expected["cylinder"].append((pos, quat))
    for mesh, batch in batch_geoms(g for g in world.geometry() if g.kind != "plane").items():
        pos, quat = BatchPoser(batch, names).poses(body_pos, body_quat)
        want = expected[mesh]
        assert len(pos) == len(want), mesh
        for (p, q), (wp, wq) in zip(zip(pos, quat, strict=True), want, strict=True):
            assert np.allclose(p, wp, atol=1e-9)
            assert np.allclose(q, wq, atol=1e-9) or np.allclose(q, -wq, atol=1e-9)


@pytest.fixture(scope="module")
def katana_viewer():
    world = World(WorldConfig(render_cameras=False))
    world.reset("katana_pick_place", 0)
    events = []
    viewer = SceneViewer(describe(world), events.append, port=0)
    yield world, viewer, events
    viewer.close()
    world.close()


def test_description_separates_static_grabbable_and_other_bodies(katana_viewer):
    world, viewer, _ = katana_viewer
    scene = viewer.scene
    assert {"table", "box1", "box2", "pickup_place", "katana_base"} <= scene.static_bodies
    assert {"katana_link5", "red_can", "green_can"} <= scene.grabbable
    assert not {"avatar", "card", "table", "katana_base"} & scene.grabbable
    assert scene.buttons == ("gripper",) and scene.robot == "katana"


def test_parked_bodies_are_hidden_and_shown_again(katana_viewer):
    world, viewer, _ = katana_viewer

    def card_hidden() -> bool:
        flags = [
            node.hidden[i]
            for node in viewer._moving
            for i, b in enumerate(np.array(node.poser.body_index))
            if viewer._body_order[b] == "card"
        ]
        assert flags
        return all(flags)

    viewer.publish(world.poses())
    assert card_hidden()
    world.step(inputs=[ShowCard()])
    world.step()
    viewer.publish(world.poses())
    assert not card_hidden()


def drag_event(phase, client_id=1, index=0, start=(0.3, 0.0, 1.1), end=(0.3, 0.1, 1.0)):
    return SimpleNamespace(
        phase=phase, client_id=client_id, instance_index=index, start_position=start, end_position=end
    )


def test_mesh_drags_become_grab_drag_release_for_one_client_at_a_time(katana_viewer):
    _, viewer, events = katana_viewer
    events.clear()
    bodies = ["katana_link5", "red_can"]
    viewer._on_drag(drag_event("start", index=0), bodies)
    viewer._on_drag(drag_event("start", client_id=2, index=1), bodies)  # someone else: ignored
    viewer._on_drag(drag_event("update", client_id=2), bodies)
    viewer._on_drag(drag_event("update", end=(0.3, 0.2, 1.0)), bodies)
    viewer._on_drag(drag_event("end"), bodies)
    assert events == [
        Grab("katana_link5", (0.3, 0.0, 1.1), (0.3, 0.1, 1.0)),
        Drag((0.3, 0.2, 1.0)),
        Release(),
    ]


def test_the_presence_box_follows_the_world_and_only_a_persons_tick_is_an_input(katana_viewer):
    """A phase that seats the person ticks "I'm at the table" without sending a Presence of its own; a tick
    in the browser (an event with a client) is the person's Presence input."""
    _, viewer, events = katana_viewer
    events.clear()
    box = viewer.controls["presence"]
    start = bool(box.value)
    viewer.show_presence(not start)
    viewer.show_presence(not start)  # unchanged: nothing sent
    assert box.value is (not start) and events == []
    for cb in box._impl.update_cb:  # what viser runs for a client's tick
        asyncio.run(cb(SimpleNamespace(client_id=7, client=None, target=box)))
    assert events == [Presence(not start)]
    viewer.show_presence(start)
    assert box.value is start and events == [Presence(not start)]


def test_a_shift_drag_slides_along_the_table_under_the_pointer(katana_viewer):
    """With Shift the target is where the pointer's ray from the camera meets the level of the grab point:
    the camera-facing plane's point and the level point lie on one ray, and the height never changes."""
    _, viewer, events = katana_viewer
    events.clear()
    eye = np.array([1.2, 0.0, 1.0])
    camera = SimpleNamespace(camera=SimpleNamespace(position=eye))
    grab = (0.4, 0.0, 0.25)  # the can on the pick-up place
    pointer = (0.5, 0.1, 0.35)  # on the view's plane: above and beside where the ray lands
    start = drag_event("start", index=1, start=grab, end=grab)
    viewer._on_drag(SimpleNamespace(**vars(start), client=camera), ["katana_link5", "red_can"], along_table=True)
    update = SimpleNamespace(**vars(drag_event("update", start=grab, end=pointer)), client=camera)
    viewer._on_drag(update, ["katana_link5", "red_can"], along_table=True)
    viewer._on_drag(drag_event("end"), ["katana_link5", "red_can"])
    grabbed, dragged, released = events
    assert grabbed == Grab("red_can", grab, grab) and released == Release()
    target = np.array(dragged.target)
    assert target[2] == grab[2]
    ray, to_pointer = target - eye, np.array(pointer) - eye
    assert np.linalg.norm(np.cross(ray, to_pointer)) < 1e-9 and ray @ to_pointer > 0  # on the pointer's ray
    assert target[0] < pointer[0] and target[1] > pointer[1]  # level: further along the ray than the plane


def test_along_table_refuses_rays_that_never_meet_the_level():
    from server.viewer.drag_plane import along_table

    assert along_table((0, 0, 1), (1, 0, 1.2), 0.5) is None  # pointing up, away from the table
    assert along_table((0, 0, 1), (1, 0, 1.0), 0.5) is None  # level with the eye
    assert along_table((0, 0, 1), (1, 0, 0.999), 0.5) is None  # meets it 500 m away
    assert along_table((0, 0, 1), (float("nan"), 0, 0.5), 0.5) is None
    assert along_table((0, 0, 1), (0.5, 0.5, 0.5), 0.5) == (0.5, 0.5, 0.5)
