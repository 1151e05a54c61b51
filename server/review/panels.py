"""The review's viser panels: timeline, the robot's camera, the learner, human inputs, reward, annotations.

`show(t)` refreshes every panel for time t, sending only what changed (an image when a newer one is
due, the plot when a reward or an episode end is passed). Callbacks are `async def` and call the
viewer's `seek`, `play`, `pause`, `step`, `next_marker`.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from studies.review.markers import MARKER_KINDS

IMAGE_WIDTH = 320  # [px] the camera panel's image is enlarged by a whole factor towards this
MAX_MARKS = 150  # slider marks drawn (all markers stay reachable through the jump buttons)
PANEL_WIDTH = 360  # [px] the right-docked panels
_LEARNER_KEYS = (
    "action",
    "selected",
    "explored",
    "reward",
    "goal",
    "motor",
    "classifier",
    "classifiers",
    "discovery",
)
_SHOWN_APART = ("event", "events", "time", "state", "predicates", "q", "q_values", "potentials", "classifier_version")


def _fmt(value: Any, limit: int = 8) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, dict):
        items = list(value.items())
        if items and all(isinstance(v, int | float) for _, v in items):  # Q-values, potentials: best first
            items.sort(key=lambda kv: -float(kv[1]))
        shown = ", ".join(f"{k}: {_fmt(v)}" for k, v in items[:limit])
        return "{" + shown + (", …" if len(items) > limit else "") + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value[:limit]) + (", …" if len(value) > limit else "") + "]"
    return json.dumps(value) if not isinstance(value, str) else value


def learner_markdown(decision) -> str:
    """The learner's state as of its latest decision: predicates, chosen action, Q-values, the hidden-state
    classifier in force, cognitive-map potentials (whichever the learner logs), then the other keys."""
    if decision is None:
        return "*No decision yet.*"
    data = decision.data
    d = data.get("details") or {}
    lines = [f"**{data.get('decision', '?')}** at {decision.t:.2f} s ({data.get('learner', '')})", ""]
    state, names = d.get("state"), d.get("predicates")
    if isinstance(state, list) and isinstance(names, list) and len(state) == len(names):
        lines.append("- predicates: `" + ", ".join(f"{n}={v}" for n, v in zip(names, state, strict=True)) + "`")
    elif state is not None:
        lines.append(f"- state: `{_fmt(state)}`")
    q = d.get("q", d.get("q_values"))
    if isinstance(q, dict):
        lines.append(f"- Q-values: `{_fmt(q)}`")
    if "classifier_version" in d:
        lines.append(f"- hidden-state classifier: version `{d['classifier_version']}`")
    if isinstance(d.get("potentials"), dict):
        lines.append(f"- map potentials: `{_fmt(d['potentials'])}`")
    keys = [k for k in _LEARNER_KEYS if k in d] + sorted(k for k in d if k not in _LEARNER_KEYS + _SHOWN_APART)
    lines += [f"- {k}: `{_fmt(d[k])}`" for k in keys]
    return "\n".join(lines)


def inputs_markdown(index, t: float) -> str:
    rows = index.inputs_until(t)
    lines = ["*dragging now*", ""] if index.dragging_at(t) else []
    if not rows:
        return "\n".join(lines + ["*No input yet.*"])
    for r in reversed(rows):
        fields = ", ".join(f"{k}={_fmt(v, 3)}" for k, v in r.data.items() if k not in ("participant", "kind"))
        lines.append(f"- {r.t:.2f} s **{r.data.get('kind')}** {fields}")
    return "\n".join(lines)


def outcomes_markdown(index, t: float) -> str:
    ends = index.outcomes_until(t)
    if not ends:
        return "*No episode ended yet.*"
    counts: dict[str, int] = {}
    for e in ends:
        o = str(e.data.get("details", {}).get("outcome", "?"))
        counts[o] = counts.get(o, 0) + 1
    last = ends[-1].data
    return (
        f"{len(ends)} episodes ended; outcomes "
        + ", ".join(f"{k}: {v}" for k, v in counts.items())
        + f"  \nlast: {last.get('phase', '')} #{last.get('trial', '')} → {last.get('details', {}).get('outcome')}"
    )


class ReviewPanels:
    def __init__(self, viewer) -> None:
        from viser import uplot

        self.viewer = viewer
        index = viewer.index
        gui = viewer.server.gui
        gui.configure_theme(control_width="large", show_share_button=False, brand_color=(40, 90, 160))
        # The panels docked to the right edge: the canvas is what is left of the view, so they never cover
        # the scene; each panel is a folder the reviewer collapses (the dock itself minimises to a rail).
        gui.main_panel.dock_right()
        gui.main_panel.set_width(PANEL_WIDTH)
        self._image_time: float | None = None
        self._interval_start: float | None = None
        marks = tuple(sorted({round(m.t, 2) for m in index.markers}))[:MAX_MARKS]
        # The timeline in a panel of its own along the bottom of the docked column: viser 1.1.1 docks to the
        # left and right edges only, and a panel floated at the canvas's bottom edge covered the table.
        self.timeline = gui.add_panel()
        with self.timeline.add_tab("Timeline"):
            self.clock = gui.add_markdown("")
            self.slider = gui.add_slider(
                "Time [s]", index.start, max(index.end, index.start + 0.01), 0.01, index.start, marks=marks or None
            )
            self.play = gui.add_button("Play", color="green")
            self.pause = gui.add_button("Pause", visible=False)
            back, forward = gui.add_button("Step back"), gui.add_button("Step forward")
            self.speed = gui.add_dropdown("Speed", ("0.25", "0.5", "1", "2", "4", "8", "16"), initial_value="1")
        self.timeline.dock_below(gui.main_panel)
        with gui.add_folder("Events"):
            kinds = ("all", *(k for k in MARKER_KINDS if any(m.kind == k for m in index.markers)))
            self.kind = gui.add_dropdown("Events", kinds, initial_value="all")
            previous, following = gui.add_button("Previous event"), gui.add_button("Next event")
            self.near = gui.add_markdown("")
        with gui.add_folder("Learner"):
            self.learner = gui.add_markdown("")
        self.image = None
        if index.cameras:
            with gui.add_folder("Robot's camera"):
                self.camera = sorted(index.cameras)[0]
                self.image = gui.add_image(np.zeros((48, 64, 3), dtype=np.uint8), label=self.camera, format="png")
        with gui.add_folder("Human inputs"):
            self.inputs = gui.add_markdown("")
        with gui.add_folder("Reward and outcomes"):
            x, cum, count = index.reward_series(index.start)
            self.plot = gui.add_uplot(
                (x, cum, count),
                (
                    uplot.Series(label="t [s]"),
                    uplot.Series(label="episode reward", stroke="#2a6fb0", width=2),
                    uplot.Series(label="reward events", stroke="#c0392b", width=2),
                ),
                title="Reward up to now",
                scales={"x": uplot.Scale(time=False)},  # session seconds, not calendar time
                axes=(uplot.Axis(label="t [s]"), uplot.Axis(label="cumulative")),
                aspect=2.0,
            )
            self.outcomes = gui.add_markdown("")
        self._add_annotations(gui)

        @self.slider.on_update
        async def _(event) -> None:
            # A reviewer's scrub only: viser also calls this, later, on the event loop, for the value our own
            # seek sets (event.client None); acting on that one could land mid-way through a later seek and
            # take the scene back to the earlier time.
            if event.client is None:
                return
            if abs(self.slider.value - viewer.t) > 0.005:  # not our own update while playing
                viewer.pause()
                viewer.seek(self.slider.value)

        @self.play.on_click
        async def _(event) -> None:
            viewer.play()

        @self.pause.on_click
        async def _(event) -> None:
            viewer.pause()

        @back.on_click
        async def _(event) -> None:
            viewer.step(-1)

        @forward.on_click
        async def _(event) -> None:
            viewer.step(1)

        @self.speed.on_update
        async def _(event) -> None:
            viewer.set_speed(float(self.speed.value))

        @previous.on_click
        async def _(event) -> None:
            viewer.next_marker(None if self.kind.value == "all" else self.kind.value, backwards=True)

        @following.on_click
        async def _(event) -> None:
            viewer.next_marker(None if self.kind.value == "all" else self.kind.value)

    def _add_annotations(self, gui) -> None:
        viewer = self.viewer
        with gui.add_folder("Annotations", expand_by_default=False):
            if viewer.annotations is None:
                gui.add_markdown("*Annotations are off: this recording is not in a study database.*")
                self.annotation_list = None
                return
            self.reviewer = gui.add_text("Reviewer", viewer.annotations.default_reviewer)
            self.note = gui.add_text("Note", "")
            bookmark = gui.add_button("Bookmark this moment")
            codes = viewer.codes or ("(no codes in the protocol)",)
            self.code = gui.add_dropdown("Code", codes, initial_value=codes[0], disabled=not viewer.codes)
            start = gui.add_button("Start coded interval", disabled=not viewer.codes)
            end = gui.add_button("End coded interval", disabled=not viewer.codes)
            self.annotation_list = gui.add_markdown("")
        self._list_annotations()

        @bookmark.on_click
        async def _(event) -> None:
            viewer.annotations.add(self.reviewer.value, "bookmark", viewer.t, None, None, self.note.value)
            self._list_annotations()

        @start.on_click
        async def _(event) -> None:
            self._interval_start = viewer.t
            self._list_annotations()

        @end.on_click
        async def _(event) -> None:
            if self._interval_start is None:
                return
            a, b = sorted((self._interval_start, viewer.t))
            viewer.annotations.add(self.reviewer.value, "interval", a, b, self.code.value, self.note.value)
            self._interval_start = None
            self._list_annotations()

    def _list_annotations(self) -> None:
        if self.annotation_list is None:
            return
        rows = self.viewer.annotations.list()
        lines = [f"Interval open from {self._interval_start:.2f} s" if self._interval_start is not None else ""]
        for r in rows[-10:]:
            span = f"{r.start_s:.2f}–{r.end_s:.2f} s" if r.end_s is not None else f"{r.start_s:.2f} s"
            lines.append(f"- {r.reviewer}: {r.kind} {r.code or ''} {span} {r.note}")
        self.annotation_list.content = "\n".join(lines) or "*None yet.*"

    # -- refresh --------------------------------------------------------------------------------------
    def show_playing(self, playing: bool) -> None:
        self.play.visible, self.pause.visible = not playing, playing

    def show(self, t: float) -> None:
        index = self.viewer.index
        self.clock.content = f"**{t:.2f} s** of {index.end:.2f} s" + (
            "  ·  *recovered file*" if index.recovered else ""
        )
        if abs(self.slider.value - t) > 1e-9:
            self.slider.value = round(t, 2)
        upcoming = [m for m in index.markers if m.t > t + 1e-6][:3]
        past = [m for m in index.markers if m.t <= t + 1e-6][-1:]
        self.near.content = (
            "  \n".join(
                [f"◀ {m.t:.2f} s {m.kind}: {m.label}" for m in past]
                + [f"▶ {m.t:.2f} s {m.kind}: {m.label}" for m in upcoming]
            )
            or "*No events.*"
        )
        self.learner.content = learner_markdown(index.decision_at(t))
        self.inputs.content = inputs_markdown(index, t)
        self.outcomes.content = outcomes_markdown(index, t)
        if self.image is not None:
            shot = index.image_at(self.camera, t)
            if shot is not None and shot[0] != self._image_time:
                from PIL import Image

                self._image_time = shot[0]
                rgb = np.asarray(Image.open(io.BytesIO(shot[1])).convert("RGB"))
                k = max(1, IMAGE_WIDTH // rgb.shape[1])  # the robot's small images, enlarged pixel for pixel
                self.image.image = rgb.repeat(k, axis=0).repeat(k, axis=1) if k > 1 else rgb
        self.plot.data = index.reward_series(t)  # a few points: one per episode end and reward
