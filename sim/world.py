"""World: one MuJoCo scene stepped by robot commands and human inputs, sensed as the robot senses it.

Only one thread may use a World (it owns the MjData and, with EGL, its renderer). A step is one control
period of `control_dt`, several physics steps of 2 ms; inputs are applied as physics in every one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim.accessors import WorldAccessors, scene_geometry
from sim.cameras import CameraRig
from sim.errors import InvalidCommandError, InvalidInputError
from sim.input_rules import BUTTONS, InputRules, unit_quat
from sim.inputs import Drag, Grab, HideCard, HumanInput, Press, Release, ShowCard
from sim.interaction import HumanHand
from sim.model_index import ModelIndex
from sim.models.katana import IR_RANGE
from sim.models.props import PARKED
from sim.observation import Observation
from sim.scenarios import Scenario, get_scenario

STATE_VERSION = 1
Command = Mapping[str, "np.ndarray | list[float] | tuple[float, ...]"]


@dataclass(frozen=True)
class WorldConfig:
    control_dt: float = 0.01  # one World.step [s]: 5 physics steps
    camera_rate_hz: float = 10.0
    image_width: int = 80
    image_height: int = 60
    render_cameras: bool = True
    leash: float = 0.10  # [m]
    teach_damping: float = 2.0  # servo damping while a person holds the arm [N m s/rad]
    card_distance: float = 0.2  # the card is held this far in front of the camera [m]
    button_hold: float = 0.3  # a press reads as pressed this long [s]


@dataclass
class WorldState:
    """A checkpoint: the full physics state plus what the person is doing. Restores bit-identically."""

    scenario: str
    physics: np.ndarray
    grab: dict | None
    card_shown: bool
    present: bool
    button_until: dict[str, float]
    next_render: float
    version: int = STATE_VERSION


@dataclass
class _Person:
    present: bool = False
    card_shown: bool = False
    button_until: dict[str, float] = field(default_factory=dict)


class World(WorldAccessors):
    """Reads of its state by name (body poses, joints, the grab, the person): `WorldAccessors`."""

    def __init__(self, config: WorldConfig | None = None):
        self.config = config or WorldConfig()
        self.scenario: Scenario | None = None
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.rules: InputRules | None = None  # what it accepts from a person: set with the scene
        self._n_substeps = max(1, round(self.config.control_dt / 0.002))

    # -- lifecycle ------------------------------------------------------------------------------------
    def reset(
        self,
        scenario: str,
        seed: int | np.random.Generator = 0,
        placement: Mapping[str, tuple[float, float]] | None = None,
        person_present: bool | None = None,
    ) -> Observation:
        """Start an episode: build the scene (once per scenario), place objects, person away or present."""
        spec = get_scenario(scenario)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        placed = spec.placement(rng, placement)  # validates before anything changes
        if self.scenario is None or self.scenario.name != spec.name:
            self._build(spec)
        m, d = self.model, self.data
        self.hand.stop()
        mujoco.mj_resetData(m, d)
        for gname, values in spec.home.items():  # the robot starts in its home pose, servos holding it
            d.qpos[self.index.groups[gname].qpos] = values
        _satisfy_joint_couplings(m, d)
        for name, (x, y) in placed.items():
            adr = self.index.free_qpos[name]
            d.qpos[adr : adr + 3] = (x, y, spec.table_top + spec.objects[name].half_height + 0.001)
            d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        self.person = _Person(present=spec.person_present if person_present is None else person_present)
        self._place_person()
        mujoco.mj_forward(m, d)
        d.ctrl[:] = 0.0
        for g in self.index.groups.values():
            d.ctrl[g.actuators] = d.qpos[g.qpos]
        self._images: dict[str, np.ndarray] = {}
        self._image_time: float | None = None
        self._next_render = 0.0
        return self._observe()

    def _build(self, spec: Scenario) -> None:
        self.close()
        scene = spec.build()
        self.scene_xml = scene
        self.model = mujoco.MjModel.from_xml_string(scene.xml)
        self.data = mujoco.MjData(self.model)
        self.scenario = spec
        self.index = ModelIndex(self.model, scene, tuple(spec.objects))
        self.rules = InputRules(spec.robot, self.grabbable(), BUTTONS[spec.robot])
        self.hand = HumanHand(self.model, self.data, self.config.leash, self.config.teach_damping)
        c = self.config
        self.rig = CameraRig(self.model, scene.cameras, c.image_width, c.image_height)
        self._card_cam = self.model.camera(spec.reward_camera).id
        self._geometry = scene_geometry(self.model, self.index)
        # each load cell's force then torque in one gather a step: sensordata[index] is (cells x 6)
        tips = self.index.fingertip_sensors
        self._tip_names = tuple(tips)
        self._tip_index = np.array([a + k for f, t in tips.values() for a in (f, t) for k in range(3)], int)

    def close(self) -> None:
        rig = getattr(self, "rig", None)
        if rig is not None:
            rig.close()

    # -- stepping -------------------------------------------------------------------------------------
    def step(self, command: Command | None = None, inputs: Iterable[HumanInput] = ()) -> Observation:
        """Apply a command (joint targets per group) and the person's inputs, advance one control step."""
        m, d = self.model, self.data
        targets = self._validate_command(command or {})
        actions, grabbing = [], self.hand.grab is not None
        for event in inputs:  # validated in order: a Drag may follow a Grab of the same step
            actions.append(self._validate_input(event, grabbing))
            grabbing = (grabbing or isinstance(event, Grab)) and not isinstance(event, Release)
        for action in actions:
            action()
        held = self.hand.grab.groups if self.hand.grab is not None else ()
        for gname, values in targets.items():
            if gname not in held:  # a held arm follows the person, not the controller
                d.ctrl[self.index.groups[gname].actuators] = values
        if self.person.card_shown or (self.person.present and self.hand.grab is not None):
            # The card and the avatar's hand follow frames of the current state, not of the last step's
            # start (what mj_step leaves in xpos), so that a restored checkpoint steps bit-identically.
            mujoco.mj_kinematics(m, d)
        self._place_person()
        if self.hand.grab is None:
            mujoco.mj_step(m, d, nstep=self._n_substeps)
        else:
            for _ in range(self._n_substeps):
                mujoco.mj_step1(m, d)  # positions and velocities first, so the spring pulls from where
                self.hand.apply()  # the hand really is, then actuation and integration
                mujoco.mj_step2(m, d)
        return self._observe()

    def _validate_command(self, command: Command) -> dict[str, np.ndarray]:
        out = {}
        for gname, values in command.items():
            group = self.index.groups.get(gname)
            if group is None:
                raise InvalidCommandError(f"unknown actuator group {gname!r}; groups: {sorted(self.index.groups)}")
            try:
                arr = np.asarray(values, dtype=float)
            except (TypeError, ValueError):
                raise InvalidCommandError(f"group {gname!r}: targets must be numbers [rad], got {values!r}") from None
            if arr.shape != group.low.shape:
                raise InvalidCommandError(
                    f"group {gname!r} takes {group.low.shape[0]} joint targets, got shape {arr.shape}"
                )
            # One comparison checks range and finiteness (NaN fails it); messages are built only on failure.
            if not ((arr >= group.low_tol) & (arr <= group.high_tol)).all():
                if not np.isfinite(arr).all():
                    raise InvalidCommandError(f"group {gname!r}: targets must be finite, got {arr.tolist()}")
                bad = (arr < group.low_tol) | (arr > group.high_tol)
                i = int(np.argmax(bad))
                raise InvalidCommandError(
                    f"group {gname!r} joint {i}: target {arr[i]!r} outside [{group.low[i]!r}, {group.high[i]!r}] rad"
                )
            out[gname] = arr
        return out

    def check_input(self, event: HumanInput, grabbing: bool | None = None) -> None:
        """Raise InvalidInputError if `step` would refuse this input; change nothing. `grabbing` says
        whether a grab is in progress when the input comes (default: as now)."""
        self._validate_input(event, self.hand.grab is not None if grabbing is None else grabbing)

    def _validate_input(self, event: HumanInput, grabbing: bool):
        """Check one input (`self.rules`) and return the closure that applies it (nothing changes until
        all are valid)."""
        self.rules.check(event, self.body_position, grabbing)
        if isinstance(event, Grab):
            point, target = np.asarray(event.point, dtype=float), np.asarray(event.target, dtype=float)
            groups = self.index.teach_groups.get(event.body, ())
            acts, qadr = self.index.joints_of(groups)
            quat = unit_quat(event.orientation)
            return lambda: self.hand.start(event.body, point, target, groups, acts, qadr, quat)
        if isinstance(event, Drag):
            target, quat = np.asarray(event.target, dtype=float), unit_quat(event.orientation)
            return lambda: self.hand.move(target, quat)
        if isinstance(event, Release):
            return self.hand.stop
        if isinstance(event, ShowCard):
            return lambda: setattr(self.person, "card_shown", True)
        if isinstance(event, HideCard):
            return lambda: setattr(self.person, "card_shown", False)
        if isinstance(event, Press):
            until = self.data.time + self.config.button_hold
            return lambda: self.person.button_until.__setitem__(event.button, until)
        return lambda: setattr(self.person, "present", event.present)  # Presence: the rules allow no other

    def set_person_present(self, present: bool) -> None:
        """The person steps up to the table or away, seen from the next step on (not an input: a
        continuing world's new round sets it as a reset would)."""
        self.person.present = present

    def _place_person(self) -> None:
        """The avatar stands across the table when present; its hand is on what it holds; the card
        is held up in front of the reward camera."""
        d, spec, idx = self.data, self.scenario, self.index
        if self.person.present:
            ax, ay = spec.avatar_xy
            d.mocap_pos[idx.avatar] = (ax, ay, 0.0)
            held = self.hand.grab_point()
            d.mocap_pos[idx.avatar_hand] = held if held is not None else (ax - 0.3, ay - 0.25, 1.0)
        else:
            d.mocap_pos[idx.avatar] = PARKED
            d.mocap_pos[idx.avatar_hand] = PARKED
        if self.person.card_shown:
            cam = self._card_cam
            R = d.cam_xmat[cam].reshape(3, 3)
            d.mocap_pos[idx.card] = d.cam_xpos[cam] - R[:, 2] * self.config.card_distance
            mujoco.mju_mat2Quat(d.mocap_quat[idx.card], d.cam_xmat[cam])
        else:
            d.mocap_pos[idx.card] = PARKED

    # -- senses ---------------------------------------------------------------------------------------
    def observe(self) -> Observation:
        """What the robot senses now, without stepping (e.g. after `set_state` restored a checkpoint)."""
        return self._observe()

    def _observe(self) -> Observation:
        d, idx, c = self.data, self.index, self.config
        if c.render_cameras and idx.cameras and d.time >= self._next_render - 1e-9:
            self._images = self.rig.render(d)
            self._image_time = d.time
            self._next_render = d.time + 1.0 / c.camera_rate_hz
        sd = d.sensordata
        ir = {}
        for name, adr in idx.ir_sensors.items():
            r = float(sd[adr])
            ir[name] = r if 0.0 <= r <= IR_RANGE else -1.0
        return Observation(
            time=float(d.time),
            joint_pos={g.name: d.qpos[g.qpos] for g in idx.groups.values()},
            joint_vel={g.name: d.qvel[g.qvel] for g in idx.groups.values()},
            fingertip_force=dict(zip(self._tip_names, sd[self._tip_index].reshape(-1, 6), strict=True)),
            ir_range=ir,
            ir_reflectance={n: (0 if r < 0 else round(255 * (1.0 - r / IR_RANGE))) for n, r in ir.items()},
            finger_force={n: float(sd[adr]) for n, adr in idx.touch_sensors.items()},
            buttons={b: d.time < self.person.button_until.get(b, -1.0) for b in BUTTONS[self.scenario.robot]},
            held=self.hand.grab.groups if self.hand.grab is not None else (),
            images=self._images,
            image_time=self._image_time,
        )

    # -- checkpoints ----------------------------------------------------------------------------------
    def get_state(self) -> WorldState:
        m, d = self.model, self.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, physics, spec)
        g = self.hand.grab
        grab = (
            None
            if g is None
            else {
                "body": g.body,
                "localpos": g.localpos.tolist(),
                "target": g.target.tolist(),
                "localmass": g.localmass,
                "groups": list(g.groups),
                "orientation": None if g.orientation is None else g.orientation.tolist(),
                "hand_velocity": None if g.hand_velocity is None else g.hand_velocity.tolist(),
                "moved_at": g.moved_at,
            }
        )
        return WorldState(
            scenario=self.scenario.name,
            physics=physics,
            grab=grab,
            card_shown=self.person.card_shown,
            present=self.person.present,
            button_until=dict(self.person.button_until),
            next_render=self._next_render,
        )

    def set_state(self, state: WorldState) -> None:
        if state.version != STATE_VERSION:
            raise InvalidInputError(f"world state version {state.version} not supported (this is {STATE_VERSION})")
        if self.scenario is None or self.scenario.name != state.scenario:
            self._build(get_scenario(state.scenario))
            self._images, self._image_time = {}, None
        m, d = self.model, self.data
        self.hand.stop()
        mujoco.mj_setState(m, d, state.physics, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.person = _Person(state.present, state.card_shown, dict(state.button_until))
        self._next_render = state.next_render
        if state.grab is not None:
            g = state.grab
            groups = tuple(g["groups"])
            acts, qadr = self.index.joints_of(groups)
            held = g.get("orientation")
            self.hand.restore(
                g["body"],
                np.array(g["localpos"]),
                np.array(g["target"]),
                g["localmass"],
                groups,
                acts,
                qadr,
                None if held is None else np.array(held),
            )
            velocity = g.get("hand_velocity")
            self.hand.grab.hand_velocity = None if velocity is None else np.array(velocity)
            self.hand.grab.moved_at = float(g.get("moved_at", 0.0))
        mujoco.mj_forward(m, d)


def _satisfy_joint_couplings(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Set each coupled joint (mimic finger, distal phalanx) from its driver, so a pose set by hand
    starts consistent instead of being snapped by the equality constraint."""
    for e in range(m.neq):
        if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj2id[e] >= 0:
            c = m.eq_data[e]
            driver = d.qpos[m.jnt_qposadr[m.eq_obj2id[e]]]
            d.qpos[m.jnt_qposadr[m.eq_obj1id[e]]] = c[0] + c[1] * driver + c[2] * driver**2
