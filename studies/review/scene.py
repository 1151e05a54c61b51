"""The scene of a recording, with no World: geoms decoded from /scene (foxglove.SceneUpdate) and body poses.

The recorder draws each MuJoCo geom as Foxglove primitives (`studies.recording.writer._geom_primitives`):
a box as a cube of full size, a sphere or ellipsoid as a sphere of diameters, a cylinder as a cylinder of
diameter and full height, a capsule as a cylinder plus two end spheres, a plane as a thin cube. Decoding
gives GeomSpecs of kinds box, ellipsoid and cylinder that draw the same shapes (a capsule is two spheres
and a cylinder in the live viewer too). Field numbers from the published Foxglove .proto files:
  SceneUpdate { deletions = 1; entities = 2 }   SceneEntity { frame_id = 2; id = 3; cubes = 8;
  spheres = 9; cylinders = 10 }   Cube/SpherePrimitive { pose = 1; size = 2; color = 3 }
  CylinderPrimitive { pose = 1; size = 2; bottom_scale = 3; top_scale = 4; color = 5 }
  Pose { position = 1; orientation = 2 }   Color { r, g, b, a = 1..4 }
"""

from __future__ import annotations

from sim.geometry import GeomSpec
from studies.recording.reader import proto_fields

_CUBES, _SPHERES, _CYLINDERS = 8, 9, 10
_COLOR_FIELD = {_CUBES: 3, _SPHERES: 3, _CYLINDERS: 5}


def _numbers(buf, count: int, default: float = 0.0) -> list[float]:
    out = [default] * count
    for f, v in proto_fields(buf):
        if 1 <= f <= count and isinstance(v, float):
            out[f - 1] = v
    return out


def _pose(buf) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    pos, xyzw = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
    for f, v in proto_fields(buf):
        if f == 1:
            pos = _numbers(v, 3)
        elif f == 2:
            xyzw = _numbers(v, 4)
    x, y, z, w = xyzw
    return (pos[0], pos[1], pos[2]), (w, x, y, z)


def _primitive(kind: int, buf, body: str) -> GeomSpec:
    pos, quat = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
    size, rgba = [0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]
    for f, v in proto_fields(buf):
        if f == 1:
            pos, quat = _pose(v)
        elif f == 2:
            size = _numbers(v, 3)
        elif f == _COLOR_FIELD[kind]:
            rgba = _numbers(v, 4)
    half = tuple(s / 2 for s in size)
    if kind == _CUBES:
        return GeomSpec(body, "box", half, pos, quat, tuple(rgba))
    if kind == _SPHERES:
        return GeomSpec(body, "ellipsoid", half, pos, quat, tuple(rgba))
    return GeomSpec(body, "cylinder", (half[0], half[2]), pos, quat, tuple(rgba))


def decode_scene_update(data: bytes) -> list[GeomSpec]:
    """The geoms of one foxglove.SceneUpdate, each on the body its entity follows (frame_id)."""
    geoms: list[GeomSpec] = []
    for f, entity in proto_fields(bytes(data)):
        if f != 2:
            continue
        fields = list(proto_fields(entity))
        body = next((bytes(v).decode() for k, v in fields if k == 2), "")
        for k, v in fields:
            if k in _COLOR_FIELD:
                geoms.append(_primitive(k, v, body))
    return geoms


def robot_of(scenario: str) -> str:
    """The robot of a recorded scenario (sim's registry), for the viewer's initial camera."""
    from sim.scenarios import SCENARIOS

    spec = SCENARIOS.get(scenario)
    if spec is not None:
        return spec.robot
    return "dexter" if scenario.startswith("dexter") else "katana"
