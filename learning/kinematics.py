"""Robot kinematics for controllers: forward kinematics and frame Jacobians with pinocchio.

Built from a robot-only MJCF (the robot's root as the one top-level body, which pinocchio's parser needs)
that the caller hands over; the root's placement in the world is given separately because the parser
drops it. Joint values are passed by name, so callers never depend on pinocchio's ordering.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin


class KinematicsError(ValueError):
    """An unknown frame or joint name."""


class RobotKinematics:
    def __init__(self, mjcf_path: str, base_position: Sequence[float] = (0.0, 0.0, 0.0)):
        self.model = pin.buildModelFromMJCF(str(mjcf_path))
        self._data = self.model.createData()
        self.base_position = np.asarray(base_position, dtype=float)
        self.joint_names = tuple(self.model.names[j] for j in range(1, self.model.njoints))
        self._q_index = {self.model.names[j]: self.model.joints[j].idx_q for j in range(1, self.model.njoints)}
        self._v_index = {self.model.names[j]: self.model.joints[j].idx_v for j in range(1, self.model.njoints)}
        self._frame_ids: dict[str, int] = {}
        self._q: np.ndarray | None = None  # the configuration the data's placements are of

    def frame_id(self, body: str) -> int:
        fid = self._frame_ids.get(body)
        if fid is None:
            if not self.model.existFrame(body, pin.FrameType.BODY):
                bodies = sorted(f.name for f in self.model.frames if f.type == pin.FrameType.BODY)
                raise KinematicsError(f"no body frame {body!r}; bodies: {bodies}")
            fid = self._frame_ids[body] = self.model.getFrameId(body, pin.FrameType.BODY)
        return fid

    def configuration(self, joints: Mapping[str, float]) -> np.ndarray:
        q = pin.neutral(self.model)
        for name, value in joints.items():
            if name not in self._q_index:
                raise KinematicsError(f"no joint {name!r}; joints: {list(self.joint_names)}")
            q[self._q_index[name]] = value
        return q

    def _update(self, joints: Mapping[str, float]) -> None:
        q = self.configuration(joints)
        if self._q is not None and np.array_equal(q, self._q):
            return  # a controller asks several things of one configuration in a step: computed once
        pin.forwardKinematics(self.model, self._data, q)
        pin.updateFramePlacements(self.model, self._data)
        self._q = q

    def position(self, body: str, joints: Mapping[str, float], offset: Sequence[float] = (0, 0, 0)) -> np.ndarray:
        """World position [m] of a point given in `body`'s frame."""
        fid = self.frame_id(body)
        self._update(joints)
        placement = self._data.oMf[fid]
        return self.base_position + placement.translation + placement.rotation @ np.asarray(offset, float)

    def rotation(self, body: str, joints: Mapping[str, float]) -> np.ndarray:
        fid = self.frame_id(body)
        self._update(joints)
        return self._data.oMf[fid].rotation.copy()

    def jacobian(
        self,
        body: str,
        joints: Mapping[str, float],
        columns: Sequence[str],
        offset: Sequence[float] = (0, 0, 0),
    ) -> np.ndarray:
        """The 3 x len(columns) translational Jacobian [m/rad] of a point on `body`, world-aligned axes."""
        fid = self.frame_id(body)
        self._update(joints)
        pin.computeJointJacobians(self.model, self._data, self._q)
        J = pin.getFrameJacobian(self.model, self._data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jv, Jw = J[:3], J[3:]
        r = self._data.oMf[fid].rotation @ np.asarray(offset, float)
        Jp = Jv - np.cross(r, Jw.T).T  # velocity of the offset point: v + w x r
        return Jp[:, [self._v_index[c] for c in columns]]
