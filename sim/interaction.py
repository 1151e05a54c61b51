"""A person's hand on the world: MuJoCo's mouse spring on a grabbed body, with a leash, and teach mode.

While a robot link is held, the actuator groups on its chain are in teach mode: every physics step their
servo targets follow the measured joint angles and their damping drops to `teach_damping`, so the arm
yields like a backdrivable, gravity-compensated arm and holds where it is left (platform-notes: stiffness
1000, kv 2 and a 10 cm leash tracked a dragged wrist to ~2 cm without yanking it).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

MIN_MOVE_INTERVAL = 0.01  # [s] a hand's target rate is taken over at least one control step
HAND_MEMORY = 0.1  # [s] with no new target for this long the hand is taken to be still


@dataclass
class GrabState:
    body: str
    body_id: int
    localpos: np.ndarray  # grab point in the body frame [m]
    target: np.ndarray  # where the hand is [m], world frame
    localmass: float  # effective mass at the grab point [kg]
    groups: tuple[str, ...]  # actuator groups in teach mode
    orientation: np.ndarray | None = None  # wxyz the hand holds the body at, if it does
    hand_velocity: np.ndarray | None = None  # [m/s] how fast the hand itself moves (target's rate)
    moved_at: float = 0.0  # [s] simulated time of the last target update


class HumanHand:
    """Applies one grab at a time to a model's data. The world owns it and validates inputs first."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, leash: float, teach_damping: float):
        self._m, self._d = model, data
        self.leash = leash
        self.teach_damping = teach_damping
        self.grab: GrabState | None = None
        self._pert = mujoco.MjvPerturb()
        self._pert.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
        self._kv_saved: dict[int, float] = {}
        self._teach_actuators = np.zeros(0, dtype=int)
        self._teach_qpos = np.zeros(0, dtype=int)

    # -- state changes -----------------------------------------------------------------------------
    def start(
        self,
        body: str,
        point: np.ndarray,
        target: np.ndarray,
        groups: tuple[str, ...],
        actuators: np.ndarray,
        qpos_adr: np.ndarray,
        orientation: np.ndarray | None = None,
    ) -> None:
        self.stop()
        m, d = self._m, self._d
        # Positions, inertia and its factorisation of the current state (not the last step's start), so
        # a grab computes the same after a checkpoint restore as in the original run.
        mujoco.mj_fwdPosition(m, d)
        bid = m.body(body).id
        R = d.xmat[bid].reshape(3, 3)
        localpos = R.T @ (point - d.xpos[bid])
        self.grab = GrabState(body, bid, localpos, target.copy(), self._effective_mass(bid, point), groups)
        self.grab.hand_velocity = self._point_velocity(bid, point)
        self.grab.moved_at = float(d.time)
        self._pert.select = bid
        self._pert.localpos[:] = localpos
        self._pert.localmass = self.grab.localmass
        self._hold(orientation)
        self._set_teach(actuators, qpos_adr)

    def restore(
        self,
        body: str,
        localpos: np.ndarray,
        target: np.ndarray,
        localmass: float,
        groups: tuple[str, ...],
        actuators: np.ndarray,
        qpos_adr: np.ndarray,
        orientation: np.ndarray | None = None,
    ) -> None:
        """Resume a grab from a checkpoint exactly as it was (no recomputed effective mass)."""
        self.stop()
        bid = self._m.body(body).id
        self.grab = GrabState(body, bid, localpos.copy(), target.copy(), localmass, groups)
        self._pert.select = bid
        self._pert.localpos[:] = localpos
        self._pert.localmass = localmass
        self._hold(orientation)
        self._set_teach(actuators, qpos_adr)

    def move(self, target: np.ndarray, orientation: np.ndarray | None = None) -> None:
        if self.grab is not None:
            g, now = self.grab, float(self._d.time)
            dt = max(now - g.moved_at, MIN_MOVE_INTERVAL)
            g.hand_velocity = (target - g.target) / dt
            g.target, g.moved_at = target.copy(), now
            if orientation is not None:
                self._hold(orientation)

    def _hold(self, orientation: np.ndarray | None) -> None:
        """Turn the rotational spring on towards `orientation` (wxyz), or leave the body free to turn."""
        translate = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
        if orientation is None:
            self._pert.active = translate
            if self.grab is not None and self.grab.orientation is None:
                return
        else:
            self._pert.active = translate | int(mujoco.mjtPertBit.mjPERT_ROTATE)
            self._pert.refquat[:] = orientation
        if self.grab is not None:
            self.grab.orientation = None if orientation is None else np.array(orientation, dtype=float)

    def stop(self) -> None:
        if self.grab is None:
            return
        d = self._d
        self._d.xfrc_applied[self.grab.body_id] = 0.0
        # Hold where it was left: the servos' targets stay at the released configuration.
        d.ctrl[self._teach_actuators] = d.qpos[self._teach_qpos]
        for act, kv in self._kv_saved.items():
            self._m.actuator_biasprm[act, 2] = kv
        self._kv_saved.clear()
        self._teach_actuators = np.zeros(0, dtype=int)
        self._teach_qpos = np.zeros(0, dtype=int)
        self.grab = None

    def _set_teach(self, actuators: np.ndarray, qpos_adr: np.ndarray) -> None:
        for act in actuators:
            self._kv_saved[int(act)] = float(self._m.actuator_biasprm[act, 2])
            self._m.actuator_biasprm[act, 2] = -self.teach_damping
        self._teach_actuators, self._teach_qpos = actuators, qpos_adr

    # -- per physics step ---------------------------------------------------------------------------
    def apply(self) -> None:
        """Before each mj_step: teach-mode servo targets and the spring force of the grab."""
        g = self.grab
        if g is None:
            return
        d = self._d
        d.ctrl[self._teach_actuators] = d.qpos[self._teach_qpos]
        point = d.xpos[g.body_id] + d.xmat[g.body_id].reshape(3, 3) @ g.localpos
        offset = g.target - point
        dist = float(np.linalg.norm(offset))
        # The leash: the spring never pulls from further than `leash`, so a far target cannot yank.
        ref = point + offset * (self.leash / dist) if dist > self.leash else g.target
        self._pert.refselpos[:] = ref
        d.xfrc_applied[g.body_id] = 0.0
        mujoco.mjv_applyPerturbForce(self._m, d, self._pert)
        # MuJoCo damps the grabbed point's absolute velocity; a hand damps it relative to its own motion,
        # so taking hold of a moving arm, or moving along with it, does not brake it dead.
        if g.hand_velocity is not None and d.time - g.moved_at <= HAND_MEMORY:
            extra = np.sqrt(self._m.vis.map.stiffness) * g.localmass * g.hand_velocity
            d.xfrc_applied[g.body_id, :3] += extra
            d.xfrc_applied[g.body_id, 3:] += np.cross(point - d.xipos[g.body_id], extra)

    def _point_velocity(self, bid: int, point: np.ndarray) -> np.ndarray:
        """Linear velocity [m/s] of a point fixed to body `bid`, world frame."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self._m, self._d, mujoco.mjtObj.mjOBJ_BODY, bid, vel, 0)
        return vel[3:] + np.cross(vel[:3], point - self._d.xpos[bid])

    def grab_point(self) -> np.ndarray | None:
        g = self.grab
        if g is None:
            return None
        d = self._d
        return d.xpos[g.body_id] + d.xmat[g.body_id].reshape(3, 3) @ g.localpos

    def _effective_mass(self, bid: int, point: np.ndarray) -> float:
        """The mass felt at `point` when pushing the body there: 3 / trace(J M^-1 J^T)."""
        m, d = self._m, self._d
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, bid)
        jac_minv = np.zeros((3, m.nv))
        mujoco.mj_solveM(m, d, jac_minv, jacp)  # row i: M^-1 J_i^T, i.e. (J M^-1) since M is symmetric
        trace = float(np.trace(jacp @ jac_minv.T))
        return 3.0 / trace if trace > 1e-12 else float(m.body_subtreemass[bid])
