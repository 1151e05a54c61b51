"""Names resolved to MuJoCo ids once per compiled scene: groups, grabbable bodies, sensors, objects."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim.scene import SceneXml

_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
# [rad]: MuJoCo clamps targets to the control range; up to this far beyond it they are accepted (soft joint
# limits let measured angles overshoot a little, and a controller holding the current angle asks for them),
# further out they are refused as absurd.
RANGE_TOLERANCE = 0.05


@dataclass(frozen=True)
class Group:
    """One actuator group of the robot (e.g. "left_arm"): position servos on joints, in command order."""

    name: str
    actuators: np.ndarray  # actuator ids
    qpos: np.ndarray  # qpos addresses of the actuated joints
    qvel: np.ndarray
    low: np.ndarray  # ctrl range [rad]
    high: np.ndarray
    low_tol: np.ndarray  # the range widened by the world's tolerance, for validation
    high_tol: np.ndarray


class ModelIndex:
    def __init__(self, model: mujoco.MjModel, scene: SceneXml, free_objects: tuple[str, ...]):
        m = model
        self.groups: dict[str, Group] = {}
        for gname, acts in scene.robot.groups.items():
            ids = np.array([m.actuator(a).id for a in acts], dtype=int)
            joints = m.actuator_trnid[ids, 0]
            self.groups[gname] = Group(
                gname,
                ids,
                m.jnt_qposadr[joints].astype(int),
                m.jnt_dofadr[joints].astype(int),
                m.actuator_ctrlrange[ids, 0].copy(),
                m.actuator_ctrlrange[ids, 1].copy(),
                m.actuator_ctrlrange[ids, 0] - RANGE_TOLERANCE,
                m.actuator_ctrlrange[ids, 1] + RANGE_TOLERANCE,
            )
        joint_group = {int(m.actuator_trnid[a, 0]): g.name for g in self.groups.values() for a in g.actuators}
        root = m.body(scene.robot.root_body).id
        self.robot_bodies = tuple(
            m.body(b).name for b in range(m.nbody) if _descends(m, b, root) and m.body_geomnum[b] > 0
        )
        self.free_objects = free_objects
        self.free_qpos = {name: int(m.jnt_qposadr[m.body(name).jntadr[0]]) for name in free_objects}
        for name in free_objects:
            assert m.jnt_type[m.body(name).jntadr[0]] == _FREE, name
        # The groups a person moves when holding a robot body: those of the actuated joints on its chain.
        self.teach_groups: dict[str, tuple[str, ...]] = {}
        for name in self.robot_bodies:
            groups: list[str] = []
            b = m.body(name).id
            while b != 0:
                for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                    g = joint_group.get(j)
                    if g is not None and g not in groups:
                        groups.append(g)
                b = int(m.body_parentid[b])
            self.teach_groups[name] = tuple(reversed(groups))
        self.grabbable = self.robot_bodies + free_objects
        # How far from a body's origin its surface can be: bounds a plausible grab point.
        self.body_radius = {name: _body_radius(m, m.body(name).id) for name in self.grabbable}
        self.cameras = scene.cameras
        self.fingertip_sensors = {
            m.sensor(s).name[: -len("_tip_force")]: (
                int(m.sensor_adr[s]),
                int(m.sensor_adr[m.sensor(m.sensor(s).name.replace("_force", "_torque")).id]),
            )
            for s in range(m.nsensor)
            if m.sensor(s).name.endswith("_tip_force")
        }
        self.ir_sensors = {
            m.sensor(s).name.removeprefix("katana_ir_"): int(m.sensor_adr[s])
            for s in range(m.nsensor)
            if m.sensor_type[s] == mujoco.mjtSensor.mjSENS_RANGEFINDER
        }
        self.touch_sensors = {
            m.sensor(s).name.removeprefix("katana_force_"): int(m.sensor_adr[s])
            for s in range(m.nsensor)
            if m.sensor_type[s] == mujoco.mjtSensor.mjSENS_TOUCH
        }
        self.grasp_sites = {m.site(s).name: s for s in range(m.nsite) if m.site(s).name.endswith(("_grasp", "_tcp"))}
        self.avatar = int(m.body_mocapid[m.body("avatar").id])
        self.avatar_hand = int(m.body_mocapid[m.body("avatar_hand").id])
        self.card = int(m.body_mocapid[m.body("card").id])
        self.bodies_with_geoms = tuple(b for b in range(m.nbody) if m.body_geomnum[b] > 0)
        self.body_names = tuple(m.body(b).name or "world" for b in self.bodies_with_geoms)
        self.posed_bodies = np.array([b for b in self.bodies_with_geoms if b != 0], dtype=int)
        self.posed_names = tuple(m.body(int(b)).name for b in self.posed_bodies)
        # Each posed body's parent frame: its MuJoCo parent body, or the nearest posed ancestor should
        # the parent have no geoms (and so no pose of its own); "world" for the root bodies.
        posed = set(self.posed_bodies.tolist())
        self.posed_parents: dict[str, str] = {}
        for b, name in zip(self.posed_bodies.tolist(), self.posed_names, strict=True):
            parent = int(m.body_parentid[b])
            while parent != 0 and parent not in posed:
                parent = int(m.body_parentid[parent])
            self.posed_parents[name] = m.body(parent).name if parent != 0 else "world"
        # Bodies that can move: welded to something with a joint, or mocap (avatar, card). The rest
        # (table, boxes, pedestal) keep the pose they had at the start.
        moving = [i for i, b in enumerate(self.posed_bodies) if m.body_weldid[b] != 0 or m.body_mocapid[b] >= 0]
        self.moving_bodies = self.posed_bodies[moving]
        self.moving_names = tuple(self.posed_names[i] for i in moving)
        # Every named body and site, and each free object's velocity address: what World's accessors read.
        self.body_ids = {m.body(b).name: b for b in range(1, m.nbody) if m.body(b).name}
        self.site_ids = {m.site(s).name: s for s in range(m.nsite) if m.site(s).name}
        self.free_qvel = {name: int(m.jnt_dofadr[m.body(name).jntadr[0]]) for name in free_objects}
        self.joint_names = {
            g.name: tuple(m.joint(int(m.actuator_trnid[a, 0])).name for a in g.actuators) for g in self.groups.values()
        }
        # Bodies that never move (welded to the world, not mocap), the world body included.
        self.static_bodies = frozenset(
            m.body(b).name or "world" for b in range(m.nbody) if m.body_weldid[b] == 0 and m.body_mocapid[b] < 0
        )

    def joints_of(self, groups: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Actuator ids and qpos addresses of the given groups, concatenated."""
        if not groups:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        return (
            np.concatenate([self.groups[g].actuators for g in groups]),
            np.concatenate([self.groups[g].qpos for g in groups]),
        )


def _descends(m: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return False


def _body_radius(m: mujoco.MjModel, body: int) -> float:
    start, n = m.body_geomadr[body], m.body_geomnum[body]
    radii = [np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g] for g in range(start, start + n)]
    return float(max(radii, default=0.05))
