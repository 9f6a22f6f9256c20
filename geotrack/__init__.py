"""geotrack: model-based 3D motion tracking with geometric constraints.

Implements Yagishita & Yamamoto, "Motion Analysis with Geometrical Constraints": the
spatio-temporal gradient constraint composed with an articulated model's Jacobian
(eqs. 1–4), fused with plane / curved-surface / curve / fixed-point constraints (eqs. 5–8)
by weighted least squares (eq. 9), and the iterative estimation of constraint surfaces
(section 3).
"""

from geotrack import _blas, _gl

_blas.pin_kernels()  # before anything imports numpy (OpenBLAS reads it once, at load)
_gl.select_backend()  # before anything imports mujoco

from geotrack.body_model import BodyModel  # noqa: E402
from geotrack.camera import Camera  # noqa: E402
from geotrack.contacts import ContactOptions  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.estimate import (  # noqa: E402
    EstimateOptions,
    EstimateRound,
    EstimateStatus,
    SurfaceEstimate,
    estimate_surface,
    estimate_surfaces,
    surface_constraints,
)
from geotrack.fitting import (  # noqa: E402
    DegenerateFitError,
    SurfaceFit,
    fit_circle,
    fit_cylinder,
    fit_plane,
    fit_sphere,
)
from geotrack.pose import InitialPose, initial_pose  # noqa: E402
from geotrack.prior import PRIOR_FAMILIES, SurfacePrior  # noqa: E402
from geotrack.surfaces import (  # noqa: E402
    Curve,
    Cylinder,
    FixedPoint,
    ImplicitSurface,
    Plane,
    SiteConstraint,
    Sphere,
    locus_from_dict,
    locus_to_dict,
)
from geotrack.tracker import (  # noqa: E402
    ISSUES,
    FrameDiagnostics,
    FrameResult,
    FrameStatus,
    Tracker,
    TrackerOptions,
    TrackResult,
    TrackStatus,
    track,
)

__all__ = [
    "BodyModel",
    "Camera",
    "GeoTrackError",
    "Plane",
    "Sphere",
    "Cylinder",
    "ImplicitSurface",
    "Curve",
    "FixedPoint",
    "SiteConstraint",
    "ContactOptions",
    "locus_to_dict",
    "locus_from_dict",
    "SurfacePrior",
    "PRIOR_FAMILIES",
    "track",
    "Tracker",
    "FrameResult",
    "ISSUES",
    "TrackerOptions",
    "TrackResult",
    "FrameDiagnostics",
    "FrameStatus",
    "TrackStatus",
    "initial_pose",
    "InitialPose",
    "estimate_surface",
    "estimate_surfaces",
    "surface_constraints",
    "SurfaceEstimate",
    "EstimateOptions",
    "EstimateRound",
    "EstimateStatus",
    "fit_plane",
    "fit_sphere",
    "fit_cylinder",
    "fit_circle",
    "SurfaceFit",
    "DegenerateFitError",
]
