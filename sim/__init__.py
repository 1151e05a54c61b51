"""sim: the MuJoCo worlds of Dyad Studio (robots, scenes, sensors, human inputs applied as physics).

Importing this package is cheap; MuJoCo loads when a world is built. Offscreen rendering defaults to
EGL (Mesa llvmpipe on CPU) unless MUJOCO_GL is already set (`sim.gl`).
"""

from sim.gl import use_egl

use_egl()
