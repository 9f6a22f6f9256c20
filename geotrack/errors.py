"""The package's one exception base."""

__all__ = ["GeoTrackError"]


class GeoTrackError(ValueError):
    """Bad input or an impossible request; the message names the argument and the fix."""
