"""The package's one exception base, and the one subclass a command line may want to tell
apart."""

__all__ = ["GeoTrackError", "GLBackendError"]


class GeoTrackError(ValueError):
    """Bad input or an impossible request; the message names the argument and the fix."""


class GLBackendError(GeoTrackError, RuntimeError):
    """No off-screen OpenGL context can be made with the chosen ``MUJOCO_GL`` backend.

    A :class:`GeoTrackError`, so every command line prints it as one line; also a
    ``RuntimeError``, since the environment, not an argument, is what is wrong.
    """
