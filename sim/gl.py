"""Which OpenGL backend MuJoCo renders offscreen with, chosen before MuJoCo is first imported.

MuJoCo reads `MUJOCO_GL` once, when `mujoco` is imported; unset, it tries GLFW, which needs a display.
`use_egl()` makes EGL (Mesa llvmpipe on the CPU, no display) the default. It is called by the packages
through which MuJoCo can be imported first (`sim`, `studies`, `server`) and by the benchmark scripts, so
the choice holds whatever imports MuJoCo first; a `MUJOCO_GL` already set (e.g. `osmesa`) wins.

It also has llvmpipe rasterise in the thread that renders (`LP_NUM_THREADS=0`, unless set): the images
are small (160 x 120 for the learners, 640 x 480 at most) and a session renders from one thread, so
llvmpipe's worker threads cost more to hand tiles to than they save. Measured beside two busy cores, the
same images bit for bit: a Dexter stereo pair at 160 x 120 1.61 -> 1.07-1.29 ms of CPU, the Katana's
camera 1.49 -> 0.78 ms, and at 640 x 480 4.24 -> 2.91 ms, wall time no longer either
(benchmarks/bench_render_threads.py).

`opengl_context(make)` turns the errors of a backend that cannot be loaded or cannot create a context into
`NoRenderingError`, which names the fix; `check_rendering()` tries it once, before a run writes anything.
This module imports MuJoCo only inside its functions: importing it must not load MuJoCo.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from functools import cache
from typing import TypeVar

from sim.errors import SimError

DEFAULT_BACKEND = "egl"
RENDER_THREADS = "0"  # llvmpipe's LP_NUM_THREADS: 0 rasterises in the calling thread
FIX = (
    "install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) and leave MUJOCO_GL unset or egl, "
    "or install OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=osmesa"
)

T = TypeVar("T")


class NoRenderingError(SimError, RuntimeError):
    """No OpenGL backend could make an offscreen context: the cameras cannot render."""


def use_egl() -> str:
    """Default `MUJOCO_GL` to EGL and llvmpipe's threads to none unless already set; the backend MuJoCo will use."""
    os.environ.setdefault("LP_NUM_THREADS", RENDER_THREADS)  # read by Mesa when it first loads, after this
    return os.environ.setdefault("MUJOCO_GL", DEFAULT_BACKEND)


def opengl_context(make: Callable[[], T]) -> T:
    """`make()` (e.g. a `mujoco.Renderer`), with a missing or failing GL backend raised as `NoRenderingError`."""
    try:
        return make()
    except (ValueError, TypeError):  # a bad size or model: the caller's mistake, not the backend's
        raise
    except Exception as exc:  # ImportError, OSError, mujoco.FatalError, PyOpenGL's errors: the backend's
        raise _no_rendering(exc) from exc


@cache  # once it worked, in this process (a failure is not cached: it raises)
def check_rendering() -> None:
    """Make (and free) a tiny offscreen renderer: `NoRenderingError` now rather than once a run has begun."""
    import mujoco

    model = mujoco.MjModel.from_xml_string('<mujoco><visual><global offwidth="32" offheight="24"/></visual></mujoco>')
    with warnings.catch_warnings(record=True) as caught:  # GLFW warns of each step that failed: part of the error
        warnings.simplefilter("always")
        try:
            mujoco.Renderer(model, 24, 32).close()
        except (ValueError, TypeError):
            raise
        except Exception as exc:
            raise _no_rendering(exc, [str(w.message) for w in caught]) from exc
    for w in caught:  # a working backend's warnings are the caller's to see
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _no_rendering(exc: Exception, notes: list[str] | tuple[str, ...] = ()) -> NoRenderingError:
    backend = os.environ.get("MUJOCO_GL") or "unset, so GLFW"
    said = [" ".join(str(exc).split()).rstrip(".") or type(exc).__name__, *(" ".join(n.split()) for n in notes)]
    detail = "; ".join(dict.fromkeys(said))
    return NoRenderingError(f"cannot render offscreen (MUJOCO_GL={backend}): {detail}; {FIX}")
