"""server package. MuJoCo renders offscreen with EGL unless MUJOCO_GL says otherwise, set before any
module of the package imports it (`sim.gl`)."""

from sim.gl import use_egl

use_egl()
