"""`dyad demo`: every scenario with a simulated person's hands, and pictures of what happened.

For each scenario the person drags a robot link and lets go, carries an object, shows the white card;
the demo prints what the world measured and saves an overview and the robot's camera views as PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.cameras import render_view
from sim.inputs import Drag, Grab, Release, ShowCard
from sim.scenarios import SCENARIOS
from sim.world import World, WorldConfig

# Which link the person takes by the wrist, and an object to carry, per scenario.
WRIST = {
    "dexter_table": "left_wam_link7",
    "dexter_gestures": "right_wam_link7",
    "katana_pick_place": "katana_link5",
}
CARRY = {
    "dexter_table": ("ball", (0.75, 0.33)),
    "dexter_gestures": ("yellow_ball", (0.8, -0.2)),
    "katana_pick_place": ("red_can", (0.36, 0.0)),
}
VIEWS = {
    "dexter": dict(lookat=(0.7, 0.0, 1.0), distance=3.4, azimuth=215.0, elevation=-22.0),
    "katana": dict(lookat=(0.25, 0.0, 0.85), distance=1.9, azimuth=140.0, elevation=-30.0),
}


def drag(world: World, body: str, offset: np.ndarray, seconds: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Grab `body` at its origin, move the hand by `offset` over `seconds`, let go; (start, end) positions."""
    bid = world.model.body(body).id
    start = world.data.xpos[bid].copy()
    world.step(inputs=[Grab(body, tuple(start), tuple(start))])
    steps = int(seconds / world.config.control_dt)
    for i in range(1, steps + 1):
        world.step(inputs=[Drag(tuple(start + offset * i / steps))])
    for _ in range(20):  # hold the last target a moment
        world.step()
    world.step(inputs=[Release()])
    return start, world.data.xpos[bid].copy()


def carry(world: World, obj: str, to_xy: tuple[float, float], top: float) -> np.ndarray:
    """Pick an object up, carry it above `to_xy` and set it down; returns where it came to rest."""
    bid = world.model.body(obj).id
    p0 = world.data.xpos[bid].copy()
    lift = p0 + np.array([0, 0, 0.15])
    dest = np.array([to_xy[0], to_xy[1], lift[2]])
    world.step(inputs=[Grab(obj, tuple(p0), tuple(p0))])
    path = [p0 + (lift - p0) * s for s in np.linspace(0, 1, 30)] + [
        lift + (dest - lift) * s for s in np.linspace(0, 1, 120)
    ]
    path += [dest + (np.array([to_xy[0], to_xy[1], p0[2]]) - dest) * s for s in np.linspace(0, 1, 40)]
    for target in path:
        world.step(inputs=[Drag(tuple(target))])
    world.step(inputs=[Release()])
    for _ in range(100):
        world.step()
    return world.data.xpos[bid].copy()


def run_demo(out: str | Path, seed: int = 0) -> int:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(image_width=160, image_height=120))
    for name, spec in SCENARIOS.items():
        world.reset(name, seed, person_present=True)
        start, end = drag(world, WRIST[name], np.array([0.0, 0.12, -0.08]))
        for _ in range(200):
            world.step()
        drift = np.linalg.norm(world.data.xpos[world.model.body(WRIST[name]).id] - end)
        obj, to_xy = CARRY[name]
        rest = carry(world, obj, to_xy, spec.table_top)
        print(
            f"{name}: dragged {WRIST[name]} {np.linalg.norm(end - start):.3f} m, drift after release "
            f"{drift * 1000:.1f} mm in 2 s; carried {obj} to ({rest[0]:.2f}, {rest[1]:.2f}) [asked {to_xy}]"
        )
        view = VIEWS[spec.robot]
        _save(out / f"{name}.png", render_view(world.model, world.data, 800, 600, **view))
        obs = world.step(inputs=[ShowCard()])
        for _ in range(int(0.1 / world.config.control_dt) + 1):
            obs = world.step()
        for cam, img in obs.images.items():
            _save(out / f"{name}_{cam}_card.png", img)
    world.close()
    print(f"pictures in {out}/")
    return 0


def _save(path: Path, rgb: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(rgb).save(path)
