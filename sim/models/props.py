"""Props of the scenes as MJCF: table, objects, boxes, the human avatar and the white reward card.

Colours are chosen so that nothing but the card can look white to a camera: every surface colour has a
channel under 0.8 and the lights add no specular highlight, while the card is emissive pure white.
"""

from __future__ import annotations

from sim.models.mjcf import vec

PARKED = (0.0, 0.0, -10.0)  # where absent bodies (avatar, card) wait, far below the floor [m]
TABLE_RGBA = (0.55, 0.4, 0.26, 1.0)
AVATAR_SKIN = (0.8, 0.6, 0.48, 1.0)
AVATAR_SHIRT = (0.2, 0.3, 0.62, 1.0)


def table(name: str, x: tuple[float, float], y: tuple[float, float], top_z: float) -> str:
    """A table whose top spans x and y [m] with its surface at top_z."""
    cx, cy = (x[0] + x[1]) / 2, (y[0] + y[1]) / 2
    hx, hy = (x[1] - x[0]) / 2, (y[1] - y[0]) / 2
    legs = "".join(
        f'<geom name="{name}_leg{i}" type="box" size="0.03 0.03 {(top_z - 0.03) / 2!r}"'
        f' pos="{sx * (hx - 0.05)!r} {sy * (hy - 0.05)!r} {-(top_z + 0.03) / 2!r}" rgba="{vec(TABLE_RGBA)}"/>'
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)))
    )
    return (
        f'<body name="{name}" pos="{cx!r} {cy!r} {top_z!r}">'
        f'<geom name="{name}_top" type="box" size="{hx!r} {hy!r} 0.015" pos="0 0 -0.015" rgba="{vec(TABLE_RGBA)}"'
        f' friction="0.8 0.01 0.001"/>{legs}</body>'
    )


def free_object(name: str, geom: str, mass: float, pos: tuple[float, float, float]) -> str:
    """A free body (it can be grabbed, carried, handed over) with one primitive geom."""
    return (
        f'<body name="{name}" pos="{vec(pos)}"><freejoint name="{name}_free"/>'
        f'<geom name="{name}_geom" {geom} mass="{mass!r}" friction="1.0 0.02 0.001" condim="4"/></body>'
    )


def open_box(name: str, pos: tuple[float, float, float], half: float, height: float, rgba: tuple) -> str:
    """A static open box (floor and four walls) to drop objects into; pos is the floor centre."""
    t = 0.005
    c = vec(rgba)
    walls = [
        f'<geom name="{name}_floor" type="box" size="{half!r} {half!r} {t!r}" pos="0 0 {t!r}" rgba="{c}"/>',
        f'<geom name="{name}_wall_px" type="box" size="{t!r} {half!r} {height / 2!r}" pos="{half!r} 0 {height / 2!r}" rgba="{c}"/>',
        f'<geom name="{name}_wall_nx" type="box" size="{t!r} {half!r} {height / 2!r}" pos="{-half!r} 0 {height / 2!r}" rgba="{c}"/>',
        f'<geom name="{name}_wall_py" type="box" size="{half!r} {t!r} {height / 2!r}" pos="0 {half!r} {height / 2!r}" rgba="{c}"/>',
        f'<geom name="{name}_wall_ny" type="box" size="{half!r} {t!r} {height / 2!r}" pos="0 {-half!r} {height / 2!r}" rgba="{c}"/>',
    ]
    return f'<body name="{name}" pos="{vec(pos)}">{"".join(walls)}</body>'


def avatar() -> str:
    """A simple human figure (mocap, no collisions) and its hand, which follows a target.

    It faces -x (towards a robot at the origin); the scene places it by setting its mocap pose.
    """
    skin, shirt = vec(AVATAR_SKIN), vec(AVATAR_SHIRT)
    return (
        f'<body name="avatar" mocap="true" pos="{vec(PARKED)}">'
        f'<geom name="avatar_legs" type="capsule" fromto="0 0 0.05 0 0 0.85" size="0.12" rgba="0.25 0.25 0.3 1" contype="0" conaffinity="0"/>'
        f'<geom name="avatar_torso" type="capsule" fromto="0 0 0.95 0 0 1.35" size="0.17" rgba="{shirt}" contype="0" conaffinity="0"/>'
        f'<geom name="avatar_shoulders" type="capsule" fromto="0 -0.22 1.42 0 0.22 1.42" size="0.07" rgba="{shirt}" contype="0" conaffinity="0"/>'
        f'<geom name="avatar_head" type="sphere" size="0.11" pos="0 0 1.65" rgba="{skin}" contype="0" conaffinity="0"/>'
        "</body>"
        f'<body name="avatar_hand" mocap="true" pos="{vec(PARKED)}">'
        f'<geom name="avatar_hand_geom" type="sphere" size="0.045" rgba="{skin}" contype="0" conaffinity="0"/>'
        "</body>"
    )


# The card: 0.20 m x 0.15 m, emissive white so it reads as white whatever the lighting.
CARD_HALF = (0.10, 0.075)


def card() -> str:
    return (
        f'<body name="card" mocap="true" pos="{vec(PARKED)}">'
        f'<geom name="card_geom" type="box" size="{CARD_HALF[0]!r} {CARD_HALF[1]!r} 0.002" material="card_white"'
        ' contype="0" conaffinity="0"/></body>'
    )


CARD_MATERIAL = '<material name="card_white" rgba="1 1 1 1" emission="1" specular="0"/>'
