"""What a viewer needs of a world, read once: `describe(world)` gives its `SceneDescription` (the geoms, which
bodies are static or grabbable, the buttons, the initial camera and poses). Plain values: a session host
sends it to the app, and the review viewer builds one from a recording.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.geometry import GeomSpec, Pose


@dataclass(frozen=True)
class CameraView:
    """The viewer's initial camera, in world coordinates; fov is vertical [rad] (as viser's)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float = 0.9
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)


# From the participant's side of the table, a little to the robot's right, so the avatar (the person
# themselves, across the table) does not block the view.
CAMERAS = {
    "katana": CameraView(position=(1.2, -1.43, 1.61), look_at=(0.44, 0.2, 0.86), fov=0.9),
    "dexter": CameraView(position=(2.95, -1.75, 2.3), look_at=(0.75, 0.05, 1.3), fov=0.9),
}


@dataclass(frozen=True)
class SceneDescription:
    """What the viewer needs of a world, read once at construction."""

    robot: str
    geoms: tuple[GeomSpec, ...]
    static_bodies: frozenset[str]  # welded to the world: sent once
    grabbable: frozenset[str]  # robot links and free objects a person may take hold of
    buttons: tuple[str, ...]
    present: bool  # the person's presence at the start
    camera: CameraView
    poses: tuple[Pose, ...]  # every body with geoms, at the start


def describe(world) -> SceneDescription:
    """The SceneDescription of a reset `sim.world.World` (call from the thread that owns it)."""
    from sim.input_rules import BUTTONS

    static = world.static_bodies()
    robot = world.robot
    return SceneDescription(
        robot=robot,
        geoms=tuple(world.geometry()),
        static_bodies=frozenset(static),
        grabbable=frozenset(world.grabbable()) - static,
        buttons=BUTTONS[robot],
        present=bool(world.person_present),
        camera=CAMERAS[robot],
        poses=tuple(world.poses()),
    )
