"""Named reads of a World's state, for studies, servers and terminations: no raw MjData or MjModel outside sim/.

As dm_control's `physics.named.data` and mink's `Configuration.get_transform_frame_to_world`: a body,
site, free object or actuator group by name, its id resolved once per compiled scene (`ModelIndex`).
Every array returned is a copy; an unknown name raises `UnknownNameError` listing the valid ones.

Two positions of a body: `body_position` is MuJoCo's kinematics (`xpos`) as the last step left it, what
a viewer draws and a person sees; `object_position` reads a free object's joint (`qpos`), the state the
next step starts from, for ground truth.
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

from sim.errors import UnknownNameError
from sim.geometry import GEOM_KINDS, GeomSpec, Pose
from sim.interaction import GrabState
from sim.model_index import Group, ModelIndex
from sim.observation import GroundTruth


def _lookup(table: Mapping, name: str, what: str):
    try:
        return table[name]
    except (KeyError, TypeError):
        plural = "bodies" if what == "body" else f"{what}s"
        raise UnknownNameError(f"no {what} {name!r}; {plural}: {sorted(table)}") from None


class WorldAccessors:
    """Mixed into `sim.world.World`: reads only, valid once the world has been reset."""

    model: mujoco.MjModel
    data: mujoco.MjData

    # -- time and scene -------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the episode's reset [s]."""
        return float(self.data.time)

    @property
    def robot(self) -> str:
        return self.scenario.robot

    @property
    def groups(self) -> dict[str, int]:
        """Actuator groups and their sizes: the shape of a command."""
        return {name: len(g.actuators) for name, g in self.index.groups.items()}

    @property
    def object_names(self) -> tuple[str, ...]:
        """The scene's free objects (ball, cans, ...)."""
        return self.index.free_objects

    def grabbable(self) -> dict[str, float]:
        """Bodies a person may grab, each with how far its surface can be from its origin [m]."""
        return {b: float(self.index.body_radius[b]) for b in self.index.grabbable}

    def static_bodies(self) -> frozenset[str]:
        """Bodies that never move (welded to the world, not mocap), "world" included."""
        return self.index.static_bodies

    def frame_parents(self) -> dict[str, str]:
        """The body tree over the bodies `poses()` returns: each one's parent body, "world" for roots."""
        return dict(self.index.posed_parents)

    @property
    def model_hash(self) -> str:
        """The compiled scene's identity: the first 16 hex digits of its MJCF's SHA-256."""
        import hashlib

        return hashlib.sha256(self.scene_xml.xml.encode()).hexdigest()[:16]

    # -- bodies and sites -----------------------------------------------------------------------------
    def _body(self, name: str) -> int:
        return _lookup(self.index.body_ids, name, "body")

    def body_position(self, name: str) -> np.ndarray:
        """A body's origin in the world frame [m] (kinematics of the last step)."""
        return self.data.xpos[self._body(name)].copy()

    def body_rotation(self, name: str) -> np.ndarray:
        """A body's rotation matrix (columns: its x, y, z axes in the world frame)."""
        return self.data.xmat[self._body(name)].reshape(3, 3).copy()

    def body_pose(self, name: str) -> Pose:
        """A body's position and wxyz orientation in the world frame."""
        b = self._body(name)
        return Pose(name, self.data.xpos[b].copy(), self.data.xquat[b].copy())

    def site_position(self, name: str) -> np.ndarray:
        """A site (e.g. "katana_tcp") in the world frame [m]."""
        return self.data.site_xpos[_lookup(self.index.site_ids, name, "site")].copy()

    def site_position_at(self, name: str, joints: Mapping[str, np.ndarray]) -> np.ndarray:
        """Where a site would be with the given groups' joints at these angles, the rest at the model's
        reference pose (forward kinematics on a scratch copy: the world itself does not change)."""
        site = _lookup(self.index.site_ids, name, "site")
        scratch = self.__dict__.get("_scratch")
        if scratch is None or scratch.model is not self.model:
            scratch = self._scratch = _Scratch(self.model)
        d = scratch.data
        d.qpos[:] = self.model.qpos0
        for group, q in joints.items():
            d.qpos[self._group(group).qpos] = q
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[site].copy()

    # -- free objects ---------------------------------------------------------------------------------
    def object_position(self, name: str) -> np.ndarray:
        """A free object's position from its joint [m] (the current state, exact)."""
        adr = _lookup(self.index.free_qpos, name, "object")
        return self.data.qpos[adr : adr + 3].copy()

    def object_velocity(self, name: str) -> np.ndarray:
        """A free object's linear velocity in the world frame [m/s]."""
        adr = _lookup(self.index.free_qvel, name, "object")
        return self.data.qvel[adr : adr + 3].copy()

    # -- the robot's joints ---------------------------------------------------------------------------
    def _group(self, name: str) -> Group:
        return _lookup(self.index.groups, name, "group")

    def joint_positions(self, group: str) -> np.ndarray:
        """The group's actuated joint angles [rad], in command order."""
        return self.data.qpos[self._group(group).qpos].copy()

    def joint_velocities(self, group: str) -> np.ndarray:
        return self.data.qvel[self._group(group).qvel].copy()

    def joint_names(self, group: str) -> tuple[str, ...]:
        """The group's actuated joints, in command order."""
        self._group(group)
        return self.index.joint_names[group]

    # -- the person -----------------------------------------------------------------------------------
    @property
    def grab(self) -> GrabState | None:
        """The person's grab in progress (read it, do not change it), or None."""
        return self.hand.grab

    @property
    def holding(self) -> str | None:
        """The body the person holds, or None."""
        return self.hand.grab.body if self.hand.grab is not None else None

    @property
    def held_groups(self) -> tuple[str, ...]:
        """The actuator groups in teach mode: those the person's grab moves."""
        return self.hand.grab.groups if self.hand.grab is not None else ()

    def grab_point(self) -> np.ndarray | None:
        """Where the person's hand holds the grabbed body, in the world frame [m], or None."""
        return self.hand.grab_point()

    @property
    def person_present(self) -> bool:
        return self.person.present

    @property
    def card_shown(self) -> bool:
        return self.person.card_shown

    def termination(self, name: str, **params):
        """A fresh termination condition of this world's scenario (`Scenario.termination`)."""
        return self.scenario.termination(name, **params)

    def geometry(self) -> list[GeomSpec]:
        """Every geom of the scene, in its body's frame: what a viewer draws."""
        return self._geometry

    # -- snapshots ------------------------------------------------------------------------------------
    def ground_truth(self) -> GroundTruth:
        d, idx = self.data, self.index
        return GroundTruth(
            time=float(d.time),
            object_pos={n: d.qpos[a : a + 3].copy() for n, a in idx.free_qpos.items()},
            object_quat={n: d.qpos[a + 3 : a + 7].copy() for n, a in idx.free_qpos.items()},
            person_present=self.person.present,
            card_shown=self.person.card_shown,
            grabbed=self.holding,
            site_pos={n: d.site_xpos[s].copy() for n, s in idx.grasp_sites.items()},
        )

    def poses(self, moving_only: bool = False) -> list[Pose]:
        """Every body with geoms (or only those that can move), in the world frame. The world body is
        the root frame itself (identity), so it has no pose of its own."""
        d, idx = self.data, self.index
        ids, names = (idx.moving_bodies, idx.moving_names) if moving_only else (idx.posed_bodies, idx.posed_names)
        pos, quat = d.xpos[ids], d.xquat[ids]  # one copy each, rows handed out
        return [Pose(name, pos[i], quat[i]) for i, name in enumerate(names)]


class _Scratch:
    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)


def scene_geometry(m: mujoco.MjModel, idx: ModelIndex) -> list[GeomSpec]:
    """The drawable geoms of a compiled scene (built once, handed out by `geometry()`)."""
    sizes = {"plane": 3, "sphere": 1, "capsule": 2, "ellipsoid": 3, "cylinder": 2, "box": 3}
    kinds = {int(getattr(mujoco.mjtGeom, f"mjGEOM_{k.upper()}")): k for k in GEOM_KINDS}
    out = []
    for b, body in zip(idx.bodies_with_geoms, idx.body_names, strict=True):
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            kind = kinds.get(int(m.geom_type[g]))
            if kind is None:
                continue
            mat = m.geom_matid[g]
            rgba = m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]
            out.append(
                GeomSpec(
                    body=body,
                    kind=kind,
                    size=tuple(float(s) for s in m.geom_size[g][: sizes[kind]]),
                    pos=tuple(float(v) for v in m.geom_pos[g]),
                    quat=tuple(float(v) for v in m.geom_quat[g]),
                    rgba=tuple(float(v) for v in rgba),
                    name=m.geom(g).name,
                )
            )
    return out
