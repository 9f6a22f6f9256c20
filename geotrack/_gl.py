"""Choose MuJoCo's off-screen OpenGL backend before ``mujoco`` is first imported.

MuJoCo reads ``MUJOCO_GL`` once, at import. A value the user set is honoured; otherwise
EGL is preferred (Mesa llvmpipe renders on the CPU without a display) and OSMesa is the
fallback. Whether the backend really works is only known when a context is made, so
:func:`gl_context_error` turns that failure into a one-line :class:`GLBackendError` naming
the backends, their packages and the fix.

A value MuJoCo does not know (``MUJOCO_GL=bogus``) would make ``import mujoco`` itself
raise, before any command line could catch it. MuJoCo is then imported with rendering
disabled (the user's value is put back at once), everything but rendering works, and the
first OpenGL context raises the error naming the valid values.
"""

import ctypes.util
import os
import platform
import sys

from geotrack.errors import GLBackendError

__all__ = ["select_backend", "backend", "gl_context_error"]

# The values MuJoCo accepts (mujoco/rendering/classic/gl_context.py, MuJoCo 3.2-4.0).
_MUJOCO_ACCEPTS = {
    "Linux": ("glx", "egl", "osmesa"),
    "Windows": ("wgl",),
    "Darwin": ("cgl",),
}
_ALWAYS = ("", "enable", "enabled", "on", "true", "1", "glfw")
_DISABLED = ("disable", "disabled", "off", "false", "0")

_CHOICES = (
    "set MUJOCO_GL=egl (off-screen; Debian packages libegl1 and libgl1-mesa-dri), "
    "MUJOCO_GL=osmesa (off-screen, software; libosmesa6) or MUJOCO_GL=glfw (needs a "
    "display; libglfw3), or unset MUJOCO_GL to let geotrack choose"
)
_FIX = (
    "Off-screen rendering needs EGL (Mesa: Debian package libegl1, with libgl1-mesa-dri) "
    "or OSMesa (Debian package libosmesa6). Install one, or set MUJOCO_GL=egl or "
    "MUJOCO_GL=osmesa before starting Python to choose the backend yourself."
)

_refused: str | None = None  # the user's MUJOCO_GL when MuJoCo would refuse it


def select_backend() -> str:
    """Set ``MUJOCO_GL`` if unset and return the backend in force.

    Returns
    -------
    str
        ``"egl"``, ``"osmesa"`` or the user's own ``MUJOCO_GL`` value.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        if "mujoco" not in sys.modules and not _accepted(chosen):
            _import_mujoco_without_gl(os.environ["MUJOCO_GL"])
            return chosen
        _match_pyopengl(chosen)
        if chosen == "glfw" and not _has_display():
            _quiet_glfw()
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


def backend() -> str:
    """The ``MUJOCO_GL`` value in force (lower case; ``"glfw"``, MuJoCo's default, when
    unset). Renders of the same scene differ slightly between backends (EGL and OSMesa
    rasterise edges differently), so the render cache keys on it."""
    return os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"


def _accepted(value: str) -> bool:
    return value in _ALWAYS + _DISABLED + _MUJOCO_ACCEPTS.get(platform.system(), ())


def _import_mujoco_without_gl(user_value: str) -> None:
    global _refused
    _refused = user_value
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    finally:
        os.environ["MUJOCO_GL"] = user_value


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _quiet_glfw() -> None:
    """Without a display GLFW cannot work at all; send its warnings (two per attempt, on
    stderr) to the ``glfw`` logger's debug level, since :func:`gl_context_error` explains."""
    try:
        import glfw
    except ImportError:
        return
    glfw.ERROR_REPORTING = "log"


def _match_pyopengl(backend: str) -> None:
    """MuJoCo's EGL/OSMesa contexts need PyOpenGL on the same platform; a value inherited
    from a parent process that used the other backend would make context creation fail."""
    if backend in ("egl", "osmesa") and "OpenGL" not in sys.modules:
        os.environ["PYOPENGL_PLATFORM"] = backend


def gl_context_error(cause: BaseException) -> GLBackendError:
    """A one-line error explaining that no OpenGL context could be made, and the fix."""
    value = os.environ.get("MUJOCO_GL", "")
    if _refused is not None:
        return GLBackendError(
            f"MUJOCO_GL={_refused!r} is not an OpenGL backend MuJoCo knows; {_CHOICES}"
        )
    if value.strip().lower() == "glfw" and not _has_display():
        return GLBackendError(
            "could not create an OpenGL context with MUJOCO_GL='glfw': GLFW needs a display "
            "and neither DISPLAY nor WAYLAND_DISPLAY is set. For off-screen rendering set "
            "MUJOCO_GL=egl (Debian packages libegl1 and libgl1-mesa-dri) or MUJOCO_GL=osmesa "
            "(libosmesa6)."
        )
    late = (
        " mujoco was imported before geotrack chose a backend: import geotrack (or "
        "sim_scenes) first, or set MUJOCO_GL."
        if not value
        else ""
    )
    detail = " ".join(f"{type(cause).__name__}: {cause}".split())  # one line
    return GLBackendError(
        f"could not create an off-screen OpenGL context with MUJOCO_GL={value!r} "
        f"({detail}).{late} {_FIX}"
    )
