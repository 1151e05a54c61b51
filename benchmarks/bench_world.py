"""World stepping and camera cost against raw MuJoCo, per scenario.

    MUJOCO_GL=egl python benchmarks/bench_world.py [--quick]

1. One World.step() (cameras off) with no command, with a command for every group, and with a grab in
   progress, against `mj_step(m, d)` called n_substeps times in a Python loop and `mj_step(m, d, nstep=n)`
   on a fresh MjData of the same model, copied from the world's state after reset. The variants run in
   interleaved rounds (a block of steps each, in a rotating order); the tables give the median over rounds
   of µs per control step, and the median of the per-round ratios to the loop baseline.
2. Camera render cost per frame at several sizes (CameraRig), and one default mujoco.Renderer.
3. The pieces of a step timed alone: World._observe(), _validate_command(), _place_person(), hand.apply().
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable as `python benchmarks/...`

from sim.gl import use_egl  # noqa: E402

use_egl()  # before MuJoCo is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from sim.cameras import CameraRig  # noqa: E402
from sim.inputs import Grab  # noqa: E402
from sim.scenarios import SCENARIOS  # noqa: E402
from sim.world import World, WorldConfig  # noqa: E402

TARGET_RATIO = 1.5
GRAB_BODY = {"dexter": "left_wam_link7", "katana": "katana_link5"}
GRAB_OFFSET = np.array([0.03, 0.0, 0.03])  # the hand pulls ~4 cm away from the grabbed link [m]
SIZES = ((64, 48), (80, 60), (160, 120), (320, 240))
DEFAULT_RENDERER_SCENARIO = "katana_pick_place"
# The raw run doing the same physics as each world variant (the grab has none: its spring is the world's
# Python, so it is set against the plain loop and its "overhead" includes the little extra contact work).
SAME_PHYSICS = {"World.step(command)": "raw nstep, same ctrl as command"}


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print()


def _time_block(fn: Callable[[int], None], n: int) -> float:
    """Seconds per call of fn(i) over i in range(n)."""
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n


def _median_per_call(fn: Callable[[int], None], n: int, rounds: int) -> float:
    return statistics.median(_time_block(fn, n) for _ in range(rounds))


def _world(scenario: str) -> World:
    w = World(WorldConfig(render_cameras=False))
    w.reset(scenario, 0)
    return w


def _commands(w: World, n: int, rng: np.random.Generator) -> list[dict[str, np.ndarray]]:
    """n commands, every group, uniform within the ctrl range: made before timing."""
    groups = w.index.groups.values()
    return [{g.name: rng.uniform(g.low, g.high) for g in groups} for _ in range(n)]


def _grab(w: World) -> Grab:
    body = GRAB_BODY[w.scenario.robot]
    point = w.data.xpos[w.model.body(body).id].copy()
    return Grab(body, tuple(point), tuple(point + GRAB_OFFSET))


# -- 1. stepping --------------------------------------------------------------------------------------
def bench_steps(scenario: str, n_steps: int, rounds: int) -> dict[str, dict[str, float]]:
    w_none, w_cmd, w_grab = _world(scenario), _world(scenario), _world(scenario)
    m, n_sub = w_none.model, w_none._n_substeps
    d_loop, d_nstep, d_ctrl = mujoco.MjData(m), mujoco.MjData(m), mujoco.MjData(m)
    for d in (d_loop, d_nstep, d_ctrl):
        mujoco.mj_copyData(d, m, w_none.data)  # same initial state as the world after reset
    commands = _commands(w_cmd, n_steps, np.random.default_rng(1))
    # The same commands as whole ctrl vectors, for a raw run that follows World.step(command)'s physics.
    ctrls = np.repeat(w_none.data.ctrl[None, :], n_steps, axis=0)
    for i, cmd in enumerate(commands):
        for gname, values in cmd.items():
            ctrls[i, w_none.index.groups[gname].actuators] = values
    w_grab.step(inputs=[_grab(w_grab)])  # send once; every later step has the grab in progress
    assert w_grab.hand.grab is not None

    def raw_loop(i: int) -> None:
        for _ in range(n_sub):
            mujoco.mj_step(m, d_loop)

    def raw_nstep(i: int) -> None:
        mujoco.mj_step(m, d_nstep, nstep=n_sub)

    def raw_ctrl(i: int) -> None:
        d_ctrl.ctrl[:] = ctrls[i]
        mujoco.mj_step(m, d_ctrl, nstep=n_sub)

    variants: dict[str, Callable[[int], None]] = {
        "raw mj_step loop": raw_loop,
        "raw mj_step nstep": raw_nstep,
        "raw nstep, same ctrl as command": raw_ctrl,
        "World.step()": lambda i: w_none.step(),
        "World.step(command)": lambda i: w_cmd.step(commands[i]),
        "World.step() grab held": lambda i: w_grab.step(),
    }
    names = list(variants)
    for fn in variants.values():  # warm-up
        _time_block(fn, max(20, n_steps // 4))
    per_round: dict[str, list[float]] = {k: [] for k in names}
    for r in range(rounds):
        order = names[r % len(names) :] + names[: r % len(names)]  # rotate so no variant always goes first
        for k in order:
            per_round[k].append(_time_block(variants[k], n_steps))
    base = per_round["raw mj_step loop"]
    # The raw runs follow the worlds' physics exactly (same state, same ctrl): the comparison is fair.
    drift = max(float(np.abs(a.qpos - b.qpos).max()) for a, b in ((w_none.data, d_loop), (w_cmd.data, d_ctrl)))
    out: dict[str, dict[str, float]] = {"_drift": {"us": drift, "min_us": 0.0, "ratio": 0.0}}
    for k in names:
        ratios = [t / b for t, b in zip(per_round[k], base, strict=True)]
        ref = per_round[SAME_PHYSICS.get(k, "raw mj_step loop")]
        out[k] = {
            "us": statistics.median(per_round[k]) * 1e6,
            "min_us": min(per_round[k]) * 1e6,
            "ratio": statistics.median(ratios),
            "over_us": statistics.median(t - r for t, r in zip(per_round[k], ref, strict=True)) * 1e6,
            "ratio_same": statistics.median(t / r for t, r in zip(per_round[k], ref, strict=True)),
        }
    for w in (w_none, w_cmd, w_grab):
        w.close()
    return out


def _rig_frame(rig: CameraRig, data: mujoco.MjData, i: int) -> None:
    rig.render(data)


def _renderer_frame(renderer: mujoco.Renderer, data: mujoco.MjData, cam: str, i: int) -> None:
    renderer.update_scene(data, camera=cam)
    renderer.render()


# -- 2. cameras ---------------------------------------------------------------------------------------
def bench_cameras(scenario: str, frames: int) -> dict[tuple[int, int], float]:
    """ms per camera frame (a rig render of all cameras, divided by their count)."""
    w = _world(scenario)
    cams = w.scene_xml.cameras
    out = {}
    for width, height in SIZES:
        rig = CameraRig(w.model, cams, width, height)
        for _ in range(5):
            rig.render(w.data)
        out[(width, height)] = _median_per_call(partial(_rig_frame, rig, w.data), 1, frames) / len(cams) * 1e3
        rig.close()
    w.close()
    return out


def bench_default_renderer(scenario: str, frames: int) -> dict[str, float]:
    """One camera at 160x120 with a plain mujoco.Renderer: the scene's own model (shadow map size 0,
    no multisampling, 640x480 offscreen buffer), and MuJoCo's stock quality (4096 shadow map, 4x MSAA)."""
    w = _world(scenario)
    cam = w.scene_xml.cameras[0]
    out = {}
    for label, stock in (
        ("mujoco.Renderer, scene's <visual>", False),
        ("mujoco.Renderer, MuJoCo stock quality", True),
    ):
        m = mujoco.MjModel.from_xml_string(w.scene_xml.xml)  # untouched by any CameraRig
        if stock:
            m.vis.quality.shadowsize, m.vis.quality.offsamples = 4096, 4
            m.vis.global_.offwidth, m.vis.global_.offheight = 640, 480
        d = mujoco.MjData(m)
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(w.model, w.data, state, spec)
        mujoco.mj_setState(m, d, state, spec)  # the world's state after reset (same model XML)
        mujoco.mj_forward(m, d)
        renderer = mujoco.Renderer(m, 120, 160)  # default flags: shadows, reflections, skybox on
        frame = partial(_renderer_frame, renderer, d, cam)
        for _ in range(3):
            frame(0)
        out[label] = _median_per_call(frame, 1, frames) * 1e3
        renderer.close()
    w.close()
    return out


def gl_renderer_string() -> str:
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        with mujoco.Renderer(m, 24, 32):
            from OpenGL import GL

            return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as exc:  # noqa: BLE001 - informational only
        return f"unknown ({exc.__class__.__name__})"


def _write_ctrl(w: World, cmd: dict[str, np.ndarray]) -> None:
    for gname, values in cmd.items():
        w.data.ctrl[w.index.groups[gname].actuators] = values


# -- 3. pieces of a step ------------------------------------------------------------------------------
def bench_pieces(scenario: str, n: int, rounds: int) -> dict[str, float]:
    w = _world(scenario)
    m, d = w.model, w.data
    cmd = _commands(w, 1, np.random.default_rng(2))[0]
    out = {
        "World._observe()": _median_per_call(lambda i: w._observe(), n, rounds),
        "World._validate_command(all groups)": _median_per_call(lambda i: w._validate_command(cmd), n, rounds),
        "World._place_person()": _median_per_call(lambda i: w._place_person(), n, rounds),
        "ctrl writes, all groups": _median_per_call(lambda i: _write_ctrl(w, cmd), n, rounds),
        "one mj_step(m, d)": _median_per_call(lambda i: mujoco.mj_step(m, d), n, rounds),
    }
    w.step(inputs=[_grab(w)])
    out["HumanHand.apply() (per substep)"] = _median_per_call(lambda i: w.hand.apply(), n, rounds)
    w.close()
    return {k: v * 1e6 for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, rounds and frames (a smoke run)")
    args = ap.parse_args()
    n_steps, rounds, frames = (100, 3, 8) if args.quick else (500, 9, 30)

    print(
        f"MuJoCo {mujoco.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}, "
        f"{os.cpu_count()} CPUs, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, GL: {gl_renderer_string()}"
    )
    print(f"{n_steps} control steps per block, {rounds} interleaved rounds, {frames} frames per camera size\n")

    print("1. World.step() cost per control step (5 physics steps of 2 ms), cameras off")
    step_results = {}
    rows = []
    for s in SCENARIOS:
        res = step_results[s] = bench_steps(s, n_steps, rounds)
        drift = res.pop("_drift")["us"]
        print(f"  {s}: max |qpos(world) - qpos(raw)| after the rounds = {drift:.1e}")
        for k, v in res.items():
            world = k.startswith("World")
            rows.append(
                (
                    s,
                    k,
                    f"{v['us']:.1f}",
                    f"{v['min_us']:.1f}",
                    f"{v['ratio']:.2f}",
                    f"{v['over_us']:+.1f}" if world else "",
                    f"{v['ratio_same']:.2f}" if world else "",
                )
            )
    _table(
        (
            "scenario",
            "variant",
            "µs/step median",
            "µs/step min",
            "÷ raw loop",
            "µs over same-physics raw",
            "÷ same-physics raw",
        ),
        rows,
    )
    print(
        "  same-physics raw: the raw loop for World.step() and the grab; for World.step(command) a raw\n"
        "  mj_step(nstep) run fed the same ctrl vectors, so it follows the same trajectory (checked above).\n"
    )

    print("2. Camera render cost per camera frame, CameraRig (shadows, reflections, skybox, MSAA off)")
    header = ("scenario", "cameras", *(f"{w}x{h} ms" for w, h in SIZES))
    rows = []
    for s in SCENARIOS:
        res = bench_cameras(s, frames)
        cams = SCENARIOS[s].build().cameras
        rows.append((s, ",".join(cams), *(f"{res[sz]:.2f}" for sz in SIZES)))
    _table(header, rows)
    rig160 = bench_cameras(DEFAULT_RENDERER_SCENARIO, frames)[(160, 120)]
    rows = [(f"CameraRig ({DEFAULT_RENDERER_SCENARIO})", f"{rig160:.2f}")]
    for label, ms in bench_default_renderer(DEFAULT_RENDERER_SCENARIO, frames).items():
        rows.append((f"{label} ({DEFAULT_RENDERER_SCENARIO})", f"{ms:.2f}"))
    _table(("renderer, one camera at 160x120", "ms/frame"), rows)

    print("3. Pieces of a step, each timed alone (µs per call)")
    pieces = {s: bench_pieces(s, max(200, n_steps), rounds) for s in SCENARIOS}
    names = list(next(iter(pieces.values())))
    _table(("piece", *SCENARIOS), [(k, *(f"{pieces[s][k]:.1f}" for s in SCENARIOS)) for k in names])

    print("Summary")
    for s, res in step_results.items():
        r = res["World.step()"]["ratio"]
        verdict = "within" if r <= TARGET_RATIO else "NOT within"
        print(f"{s}: world step / raw mj_step loop = {r:.2f} ({verdict} the target {TARGET_RATIO})")
        for k in ("World.step(command)", "World.step() grab held"):
            rk = res[k]["ratio"]
            flag = "within" if rk <= TARGET_RATIO else "OVER"
            print(
                f"    {k} / raw mj_step loop = {rk:.2f} ({flag} {TARGET_RATIO}); "
                f"/ same-physics raw = {res[k]['ratio_same']:.2f}"
            )


if __name__ == "__main__":
    main()
