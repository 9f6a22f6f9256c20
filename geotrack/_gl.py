"""Choose MuJoCo's off-screen OpenGL backend before ``mujoco`` is first imported.

MuJoCo reads ``MUJOCO_GL`` once, at import. A value the user set is honoured; otherwise
EGL is preferred (Mesa llvmpipe renders on the CPU without a display) and OSMesa is the
fallback. Whether the backend really works is only known when a context is made, so
:func:`gl_context_error` turns that failure into a message naming both backends and the fix.
"""

import ctypes.util
import os
import sys

__all__ = ["select_backend", "gl_context_error"]

_FIX = (
    "Off-screen rendering needs EGL (Mesa: Debian package libegl1, with libgl1-mesa-dri) "
    "or OSMesa (Debian package libosmesa6). Install one, or set MUJOCO_GL=egl or "
    "MUJOCO_GL=osmesa before starting Python to choose the backend yourself."
)


def select_backend() -> str:
    """Set ``MUJOCO_GL`` if unset and return the backend in force.

    Returns
    -------
    str
        ``"egl"``, ``"osmesa"`` or the user's own ``MUJOCO_GL`` value.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        _match_pyopengl(chosen)
        return chosen
    if "mujoco" in sys.modules:
        # too late: mujoco has already bound its (on-screen GLFW) backend
        return "glfw"
    if ctypes.util.find_library("EGL"):
        chosen = "egl"
    elif ctypes.util.find_library("OSMesa"):
        chosen = "osmesa"
    else:
        chosen = "egl"  # fails at context creation with gl_context_error's message
    os.environ["MUJOCO_GL"] = chosen
    _match_pyopengl(chosen)
    return chosen


def _match_pyopengl(backend: str) -> None:
    """MuJoCo's EGL/OSMesa contexts need PyOpenGL on the same platform; a value inherited
    from a parent process that used the other backend would make context creation fail."""
    if backend in ("egl", "osmesa") and "OpenGL" not in sys.modules:
        os.environ["PYOPENGL_PLATFORM"] = backend


def gl_context_error(cause: BaseException) -> RuntimeError:
    """An error explaining that no off-screen OpenGL context could be made."""
    backend = os.environ.get("MUJOCO_GL", "")
    late = (
        " mujoco was imported before geotrack chose a backend: import geotrack (or "
        "sim_scenes) first, or set MUJOCO_GL."
        if not backend
        else ""
    )
    return RuntimeError(
        f"could not create an off-screen OpenGL context with MUJOCO_GL={backend!r} "
        f"({type(cause).__name__}: {cause}).{late} {_FIX}"
    )
