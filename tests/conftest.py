"""Choose the off-screen OpenGL backend before any test module imports mujoco."""

import geotrack  # noqa: F401  (geotrack/_gl.py sets MUJOCO_GL on import)
