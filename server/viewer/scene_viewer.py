"""SceneViewer: mirrors a World into a viser server and turns what the participant does there into inputs.

Static geoms are sent once; moving bodies are a few batched mesh nodes whose instance poses are updated
in one `server.atomic()` block and flushed (`publish`, 30 Hz from the session thread). Bodies parked
below the floor (the absent avatar, the hidden card) are drawn at scale 0. Shadows and the environment
map are off: software WebGL renders them at 0.4 fps (platform-notes).

Every viser callback is `async def` and only calls `submit(event)`: the session thread alone owns the
world. While a paced round waits for "Start the round" (`show_ready(True)`) the scene is frozen: what the
participant does then is not submitted but said on screen (`EARLY_INPUT_NOTICE`); letting go still is.
The server binds 127.0.0.1 and, given a `viewer_key`, answers only handshakes that carry it
(`server.viewer.viewer_key`): participants reach it only through the app's token-checked relay, which
alone holds the key.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from server.live.input_queue import LETTING_GO  # pass even before a round starts, as the queue keeps them
from server.viewer.drag_plane import along_table
from server.viewer.scene_batches import BatchPoser, GeomBatch, PoseTolerance, batch_geoms, stack_poses
from server.viewer.scene_description import SceneDescription
from sim.geometry import Pose
from sim.inputs import Drag, Grab, HideCard, HumanInput, Presence, Press, Release, ShowCard

HIDDEN_BELOW = -5.0  # [m]: bodies parked lower than this are not drawn
CARD_SECONDS = 3.0  # how long "Show white card" holds the card up [s]
EARLY_INPUT_NOTICE = (
    "**The round has not started: press Start the round first.** What you just did was not applied; "
    "the robot and the objects stay where they are until you start the round."
)


@dataclass
class _Node:
    handle: object  # viser BatchedMeshHandle
    poser: BatchPoser
    hidden: np.ndarray  # per instance: drawn at scale 0


class SceneViewer:
    def __init__(
        self,
        scene: SceneDescription,
        submit: Callable[[HumanInput], object],
        port: int = 8100,
        host: str = "127.0.0.1",
        label: str = "Dyad Studio",
        instructions: str = "",
        on_ready: Callable[[], object] | None = None,
        viewer_key: str | None = None,
        pose_tolerance: PoseTolerance | None = None,
    ):
        """`instructions`: the protocol's text, shown in the panel. `on_ready`: a "Start the round" button
        (hidden until `show_ready`) for sessions the participant paces; it calls `on_ready()`.
        `viewer_key`: the secret a client's handshake must carry (None: viser as shipped, any local client).
        `pose_tolerance`: what `publish` leaves unsent (None: every node, each time)."""
        import viser

        from server.viewer.viewer_key import keyed_server

        self.scene = scene
        self._forward = submit
        self._waiting = False  # a paced round waits for "Start the round": inputs are refused and said so
        self.early_inputs = 0  # inputs refused that way (status)
        self._notice = None
        self._instructions = instructions.strip()
        self._on_ready = on_ready
        self._ready = None
        # viser prints a banner with its own URL even when not verbose; that URL bypasses the app's
        # token check (and is unreachable off this machine), so keep it off the operator's console.
        self.viewer_key = viewer_key
        self.pose_tolerance = pose_tolerance
        with contextlib.redirect_stdout(io.StringIO()), keyed_server(viewer_key):
            self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self.port = self.server.get_port()
        self._lock = threading.Lock()  # publish and set_status may come from different threads
        self._dragging: int | None = None  # the client holding something; others cannot grab meanwhile
        self._drag_height: float | None = None  # a Shift-drag's level [m]: it moves along the table
        self._card_timer: asyncio.TimerHandle | None = None
        self._moving: list[_Node] = []
        self._body_order: list[str] = []
        self._sent: tuple[np.ndarray, np.ndarray] | None = None  # every body's (pos, wxyz) as last sent
        self.drag_targets: dict[str, tuple[str, int]] = {}  # body -> (scene node, instance) that drags it
        self.controls: dict[str, object] = {}  # the panel's inputs by role: show_card, hold_card, gripper, ...
        try:
            self._configure()
            self._add_nodes(scene.poses)
            self._add_gui()
        except Exception:
            self.server.stop()  # its thread and port must not outlive a failed viewer
            raise

    # -- scene ----------------------------------------------------------------------------------------
    def _configure(self) -> None:
        s, cam = self.server, self.scene.camera
        s.scene.set_up_direction("+z")
        # Our own lights, no shadows and no environment map: software WebGL renders those at 0.4 fps,
        # and viser's default lights without the map wash the colours out.
        s.scene.configure_default_lights(enabled=False, cast_shadow=False)
        s.scene.configure_environment_map(hdri=None)
        s.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(80, 72, 64), intensity=1.4)
        s.scene.add_light_directional("/lights/key", intensity=1.6, position=(1.5, -1.0, 3.0))
        s.gui.configure_theme(control_layout="floating", show_share_button=False, brand_color=(40, 90, 160))
        s.initial_camera.up = cam.up
        s.initial_camera.fov = cam.fov
        s.initial_camera.position = cam.position
        s.initial_camera.look_at = cam.look_at

    def _add_nodes(self, poses: list[Pose]) -> None:
        """Static geoms once, placed; moving ones as batches (grabbable ones draggable) for `publish`."""
        names, body_pos, body_quat = stack_poses(poses)
        self._body_order = names
        static = [g for g in self.scene.geoms if g.body in self.scene.static_bodies]
        moving = [g for g in self.scene.geoms if g.body not in self.scene.static_bodies]
        groups = {
            "static": static,
            "grabbable": [g for g in moving if g.body in self.scene.grabbable],
            "other": [g for g in moving if g.body not in self.scene.grabbable],
        }
        for role, geoms in groups.items():
            for mesh, batch in batch_geoms(geoms).items():
                poser = BatchPoser(batch, names)
                handle = self._add_batch(f"/{role}/{mesh}", batch, poser, body_pos, body_quat)
                if role == "grabbable":
                    self._make_draggable(handle, list(batch.bodies))
                if role != "static":
                    self._moving.append(_Node(handle, poser, np.zeros(len(batch), dtype=bool)))

    def _add_batch(self, name, batch: GeomBatch, poser: BatchPoser, body_pos, body_quat):
        pos, quat = poser.poses(body_pos, body_quat)
        rgba = np.array(batch.rgba)
        vertices, faces = _unit_mesh(batch.mesh)
        opacities = rgba[:, 3].astype(np.float32) if np.any(rgba[:, 3] < 1.0) else None
        hidden = body_pos[poser.body_index, 2] < HIDDEN_BELOW
        return self.server.scene.add_batched_meshes_simple(
            name,
            vertices,
            faces,
            batched_wxyzs=quat,
            batched_positions=pos,
            batched_scales=np.where(hidden[:, None], 0.0, poser.scale),
            batched_colors=batch.colours(),
            batched_opacities=opacities,
            opacity=1.0 if opacities is not None else None,
            cast_shadow=False,
            receive_shadow=False,
            lod="off",
        )

    def _make_draggable(self, handle, bodies: list[str]) -> None:
        for i, body in enumerate(bodies):
            self.drag_targets.setdefault(body, (handle.name, i))

        @handle.on_drag
        async def _(event) -> None:
            self._on_drag(event, bodies)

        @handle.on_drag("left", modifier="shift")
        async def _(event) -> None:
            self._on_drag(event, bodies, along_table=True)

    def publish(self, poses: list[Pose]) -> int:
        """Send the moving bodies' current poses (from the session thread); the number of nodes sent.

        With a `pose_tolerance`, a node none of whose bodies moved more than it since that node was last
        sent is not sent again (the picture is already that close), and when no node is, nothing is sent
        at all: a resting scene costs neither the session's thread nor viser's serialising and sending."""
        tolerance = self.pose_tolerance
        names, body_pos, body_quat = stack_poses(poses)
        if names != self._body_order:
            raise ValueError("the world's bodies changed; a new scene needs a new SceneViewer")
        sent = self._sent
        if tolerance is None or sent is None:
            due = self._moving
        else:
            moved = tolerance.moved(sent, body_pos, body_quat)  # per body
            if not moved.any():
                return 0
            due = [node for node in self._moving if moved[node.poser.body_index].any()]
        hidden_body = body_pos[:, 2] < HIDDEN_BELOW
        with self._lock, self.server.atomic():
            for node in due:
                pos, quat = node.poser.poses(body_pos, body_quat)
                node.handle.batched_positions = pos.astype(np.float32)
                node.handle.batched_wxyzs = quat.astype(np.float32)
                hidden = hidden_body[node.poser.body_index]
                if not np.array_equal(hidden, node.hidden):  # the card or the person came or went
                    node.handle.batched_scales = np.where(hidden[:, None], 0.0, node.poser.scale).astype(np.float32)
                    node.hidden = hidden
        self.server.flush()
        if sent is None or due is self._moving:
            self._sent = (body_pos, body_quat)
        else:  # the bodies of the nodes sent are as sent now; the others as they were
            index = np.unique(np.concatenate([node.poser.body_index for node in due]))
            sent[0][index], sent[1][index] = body_pos[index], body_quat[index]
        return len(due)

    # -- panels ---------------------------------------------------------------------------------------
    def _add_gui(self) -> None:
        gui = self.server.gui
        self._status = gui.add_markdown("**Connecting to the robot…**")
        if self._on_ready is not None:
            self._ready = gui.add_button("Start the round", visible=False, color="green", hint="When you are ready")

            self.controls["ready"] = self._ready

            @self._ready.on_click
            async def _(event) -> None:
                self._on_ready()

            self._notice = gui.add_markdown(EARLY_INPUT_NOTICE, visible=False)
            self.controls["early_input_notice"] = self._notice

        if self._instructions:
            with gui.add_folder("Instructions"):
                gui.add_markdown(self._instructions)
        with gui.add_folder("Your hands"):
            gui.add_markdown(
                "Drag the robot's arm or an object with the mouse to move it; hold **Shift** while dragging "
                "to slide it along the table."
            )
            show = gui.add_button(
                "Show white card", hint=f"Hold the white card up to the robot's camera for {CARD_SECONDS:g} s"
            )
            hold = gui.add_checkbox("Keep the card up", False, hint="Hold the white card up until you untick this")
            if "gripper" in self.scene.buttons:
                gripper = gui.add_button("Open gripper", hint="Press the button on the robot's gripper")

                @gripper.on_click
                async def _(event) -> None:
                    self._submit(Press("gripper"))

            presence = gui.add_checkbox(
                "I'm at the table", self.scene.present, hint="Step up to or away from the table"
            )

        self.controls.update(show_card=show, hold_card=hold, presence=presence)
        if "gripper" in self.scene.buttons:
            self.controls["gripper"] = gripper

        @show.on_click
        async def _(event) -> None:
            self._submit(ShowCard("white"))
            if self._card_timer is not None:
                self._card_timer.cancel()
            loop = asyncio.get_running_loop()
            self._card_timer = loop.call_later(CARD_SECONDS, self._end_card, hold)

        @hold.on_update
        async def _(event) -> None:
            self._submit(ShowCard("white") if hold.value else HideCard())

        @presence.on_update
        async def _(event) -> None:
            if event.client_id is not None:  # the person ticked it (not `show_presence` keeping it in sync)
                self._submit(Presence(bool(presence.value)))

    def _end_card(self, hold) -> None:
        self._card_timer = None
        if not hold.value:
            self._submit(HideCard())

    def show_ready(self, visible: bool) -> None:
        """Show or hide the "Start the round" button (a viewer made with `on_ready`); while it shows, the
        round has not started and inputs other than letting go are refused, with `EARLY_INPUT_NOTICE`."""
        if self._ready is not None:
            with self._lock:
                self._waiting = visible
                if self._ready.visible != visible:
                    self._ready.visible = visible
                if not visible and self._notice is not None and self._notice.visible:
                    self._notice.visible = False

    def _submit(self, event: HumanInput) -> None:
        """Forward a participant's input, unless the round has not started (then say so on screen)."""
        if self._waiting and not isinstance(event, LETTING_GO):
            self.early_inputs += 1
            if self._notice is not None and not self._notice.visible:
                with self._lock:
                    self._notice.visible = True
            return
        self._forward(event)

    def show_presence(self, present: bool) -> None:
        """Keep "I'm at the table" ticked as the world has it (a protocol phase can seat or remove the person)."""
        box = self.controls.get("presence")
        if box is not None and box.value != present:
            with self._lock:
                box.value = present

    def set_status(self, text: str) -> None:
        """Markdown for the status panel: what the robot is doing, the episode and round."""
        with self._lock:
            if self._status.content != text:
                self._status.content = text

    @property
    def status_text(self) -> str:
        """The status panel's markdown, as the participant sees it."""
        return str(self._status.content)

    @property
    def instructions(self) -> str:
        """The protocol's instructions, shown in the panel's folder of that name ("" when none)."""
        return self._instructions

    # -- interaction ----------------------------------------------------------------------------------
    def _on_drag(self, event, bodies: list[str], along_table: bool = False) -> None:
        """A mesh drag from the browser: start → Grab, update → Drag, end → Release (one client at a time).
        With Shift (`along_table`) the target follows the pointer over the level plane of the grab point."""
        if event.phase == "start":
            if self._dragging is not None or event.instance_index is None:
                return
            if self._waiting:  # the round has not started: this drag is refused (and said so) to its end
                self._submit(Grab(bodies[event.instance_index], tuple(event.start_position), self._drag_target(event)))
                return
            self._dragging = event.client_id
            point = tuple(event.start_position)
            self._drag_height = point[2] if along_table else None
            self._submit(Grab(bodies[event.instance_index], point, self._drag_target(event)))
        elif event.client_id == self._dragging:
            if event.phase == "update":
                self._submit(Drag(self._drag_target(event)))
            elif event.phase == "end":
                self._dragging = None
                self._submit(Release())

    def _drag_target(self, event) -> tuple[float, float, float]:
        pointer = tuple(event.end_position)
        if self._drag_height is None:
            return pointer
        level = along_table(event.client.camera.position, pointer, self._drag_height)
        return level if level is not None else (pointer[0], pointer[1], self._drag_height)

    @property
    def client_count(self) -> int:
        return len(self.server.get_clients())

    def close(self) -> None:
        self.server.stop()


def _unit_mesh(mesh: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    if mesh == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    elif mesh == "cylinder":
        m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=24)
    elif mesh == "box":
        m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    else:
        raise ValueError(f"unknown unit mesh {mesh!r}; meshes: sphere, cylinder, box")
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)
