"""What a user knows about a scene's constraint surfaces before tracking (paper, sec. 3–4).

The section-3 estimation needs a description, not the surface: which body sites lie on a
common surface, the surface's family, and any direction the user can honestly state. The
paper's skier (sec. 4.1) is "the skis stay on the slope, a plane", its inclination unknown;
the door (sec. 4.2) is "the hand runs on a circle around the hinge, in the horizontal plane
at the handle's height", so the circle's normal is known to be the vertical while its
centre, radius and height are not. A :class:`SurfacePrior` holds exactly that and nothing
measured from the ground truth: the true surfaces stay in ``SiteConstraint``.

Family ``"point"`` says the sites stay where they are in the first frame (a planted foot):
the first pose is given to every tracker, so the fixed points follow from it and nothing
is estimated. Family ``"contact"`` says the sites touch a flat ground now and then (a
walker's heels and toes), ``direction`` its upward normal: when, and where, is found
during tracking (``geotrack.ContactOptions``), the ground's height from the first pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geotrack.errors import GeoTrackError
from geotrack.surfaces import _unit

__all__ = ["PRIOR_FAMILIES", "SurfacePrior"]

#: The surface families section 3 can estimate (``geotrack.estimate_surface``).
FAMILIES = ("plane", "sphere", "cylinder", "circle")
#: Those, "point" (fixed at frame 0) and "contact" (on the ground now and then).
PRIOR_FAMILIES = (*FAMILIES, "point", "contact")


@dataclass(frozen=True)
class SurfacePrior:
    """Sites known to share one surface of a known family (and maybe a known direction).

    Attributes
    ----------
    sites : tuple of str
        MJCF site names of the body model that lie on the surface in every frame.
    family : {"plane", "sphere", "cylinder", "circle", "point", "contact"}
        The surface's shape, as ``family`` of :func:`geotrack.estimate_surface`; "point":
        each site stays at its frame-0 position; "contact": the sites rest on a flat
        ground now and then (found during tracking).
    direction : tuple of 3 floats or None
        A known unit direction, world frame (normalised here), passed to
        ``estimate_surface(direction=...)``: the normal of a "plane", the normal of a
        "circle"'s plane (its cylinder axis), an axis hint for a "cylinder", the ground's
        upward normal for "contact" (None: contacts from speed alone). None when the
        user does not know it; never for "sphere" or "point".
    weight : float
        Weight ``w_i`` (eq. 9) the user gives the constraint once the surface is known,
        relative to the pixel block as in :class:`geotrack.SiteConstraint`.
    """

    sites: tuple
    family: str
    direction: tuple | None = None
    weight: float = 1.0

    def __post_init__(self):
        sites = (self.sites,) if isinstance(self.sites, str) else tuple(self.sites)
        if not sites or not all(isinstance(s, str) and s for s in sites):
            raise GeoTrackError(
                f"SurfacePrior sites must be a non-empty sequence of site names; got {self.sites!r}"
            )
        if len(set(sites)) != len(sites):
            raise GeoTrackError(f"SurfacePrior sites must be distinct; got {list(sites)}")
        if self.family not in PRIOR_FAMILIES:
            raise GeoTrackError(
                f"SurfacePrior family must be one of {', '.join(PRIOR_FAMILIES)}; "
                f"got {self.family!r}"
            )
        direction = self.direction
        if direction is not None:
            if self.family in ("sphere", "point"):
                raise GeoTrackError(
                    f"SurfacePrior direction has no meaning for family={self.family!r}; "
                    f"leave it None"
                )
            direction = tuple(float(x) for x in _unit(direction, "SurfacePrior direction"))
        if not (np.isfinite(self.weight) and self.weight > 0):
            raise GeoTrackError(f"SurfacePrior weight must be > 0; got {self.weight!r}")
        object.__setattr__(self, "sites", sites)
        object.__setattr__(self, "direction", direction)
        object.__setattr__(self, "weight", float(self.weight))

    def to_dict(self) -> dict:
        """JSON-ready description (inverse: :meth:`from_dict`)."""
        return {
            "sites": list(self.sites),
            "family": self.family,
            "direction": None if self.direction is None else list(self.direction),
            "weight": self.weight,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SurfacePrior:
        try:
            return cls(d["sites"], d["family"], d.get("direction"), d.get("weight", 1.0))
        except (KeyError, TypeError) as err:
            raise GeoTrackError(
                f"a surface prior needs 'sites' and 'family' (optionally 'direction', "
                f"'weight'); got {d!r}"
            ) from err
