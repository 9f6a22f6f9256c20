"""Fit the body model's joint rates to measured 2D image motion (the "then fit" step).

Model points attached to bodies (``ModelPoints``) are seen at pixels ``u_i`` at the
current pose; optical flow says where they are in the next frame, ``t_i`` (N, 2). The
update minimises, over q̇ and re-linearised a few times (Gauss–Newton),

    Σ_i ρ_i |t_i − π(p_i(q ⊕ q̇))|²  +  Σ_j (w_j s)² (c_jᵀ q̇ − e_j)²  +  μ |q̇|²

where the first-order image motion of a point is ``P_i R J_i q̇`` — ``P_i`` the (2, 3)
projection Jacobian (``Camera.projection_jacobian``), ``R`` the world-to-camera rotation,
``J_i`` the point Jacobian of eq. (3). Each point gives two rows (u and v), built with the
tracker's own :func:`geotrack.rows.pixel_rows` by passing the rows of ``P_i`` in place of
``G``: the u row of ``P_i`` is G of eq. (2) with ``(E_X, E_Y) = (1, 0)``, the v row with
``(0, 1)``, so eq. (4) measures the motion along each image axis. The
constraint rows (eq. 8, sec. 2.3), their weight normalisation ``s`` (the Frobenius norm of
the weighted pixel block) and the damping μ are the tracker's (:mod:`geotrack.rows`,
:mod:`geotrack.fusion`), so a weight means the same as in eq. (9).

Why iterate: flow measures the full 2D displacement (not just its component along the
gradient as in eq. 1), so the target is fixed and the only error of a single solve is the
linearisation of the projection and of the joint rotations; re-linearising removes it.
Exact targets on the test arm (largest joint step 0.03 / 0.15 / 0.3 rad): the joint error
after 1, 2, 4 solves is 8e-4 / 2e-6 / 1e-11, 0.018 / 4e-5 / 6e-11 and 0.067 / 5e-4 / 2e-9
rad, hence 4 iterations by default (a tolerance stops earlier when the update is tiny).

Robust loss: iteration 0 is plain least squares because its residuals are the motion
itself (a fast limb would look like an outlier); from iteration 1 on residuals are fit
errors and each point gets the Huber weight ``ρ_i = min(1, δ / |r_i|)`` (IRLS), δ in pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.fusion import solve_stacked
from geotrack.rows import constraint_rows, pixel_rows
from geotrack.visibility import ModelPoints

__all__ = ["FitOptions", "FitResult", "fit_to_targets", "project_points"]

_ROBUST = ("huber", "none")


@dataclass(frozen=True)
class FitOptions:
    """How measured image motion is turned into joint rates.

    Attributes
    ----------
    iterations : int
        Gauss–Newton re-linearisations per frame (>= 1).
    tolerance : float
        Stop early when ``max |q̇|`` of an update is below this (radians or metres).
    robust : {"huber", "none"}
        Loss on each point's 2D residual (IRLS from the second iteration).
    huber_px : float
        Huber threshold δ, pixels: fit errors above it count linearly. 1 px is above DIS's
        and Farneback's error on textured surfaces (docs/facts.md: 0.03–0.15 px on an exact
        pair) and below a wrong-surface flow vector at a silhouette.
    damping : float
        Relative Tikhonov damping of :func:`geotrack.fusion.solve_stacked`.
    """

    iterations: int = 4
    tolerance: float = 1e-6
    robust: str = "huber"
    huber_px: float = 1.0
    damping: float = 1e-6

    def __post_init__(self):
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise GeoTrackError(
                f"FitOptions.iterations must be an integer >= 1; got {self.iterations!r}"
            )
        if self.robust not in _ROBUST:
            raise GeoTrackError(
                f"FitOptions.robust must be one of {', '.join(_ROBUST)}; got {self.robust!r}"
            )
        for name in ("tolerance", "huber_px", "damping"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise GeoTrackError(f"FitOptions.{name} must be > 0; got {value!r}")


@dataclass(frozen=True, eq=False)
class FitResult:
    """Outcome of one frame's fit.

    Attributes
    ----------
    qpos : ndarray of shape (nq,)
        The fitted pose (the input pose if the solve failed).
    iterations : int
        Gauss–Newton iterations done.
    residuals_px : ndarray of shape (N,)
        ``|t_i − π(p_i)|`` at the fitted pose, pixels.
    ok : bool
        False when a solve gave a non-finite update or no point was in front of the camera.
    """

    qpos: np.ndarray
    iterations: int
    residuals_px: np.ndarray
    ok: bool


def project_points(body: BodyModel, camera: Camera, qpos, points: ModelPoints) -> np.ndarray:
    """Pixels (N, 2) as (u, v) of body-attached ``points`` at pose ``qpos``."""
    xpos, xmat = body.body_poses(qpos)
    return camera.project(points.world(xpos, xmat))


def _huber(res: np.ndarray, delta: float) -> np.ndarray:
    return np.minimum(1.0, delta / np.maximum(res, 1e-12))


def fit_to_targets(
    body: BodyModel,
    camera: Camera,
    qpos,
    points: ModelPoints,
    targets,
    constraints=(),
    options: FitOptions = FitOptions(),
) -> FitResult:
    """Gauss–Newton fit of the pose to target pixels of body-attached points.

    Parameters
    ----------
    body : BodyModel
    camera : Camera
    qpos : ndarray of shape (nq,)
        Start pose (the previous frame's estimate).
    points : ModelPoints
        N points fixed to bodies.
    targets : ndarray of shape (N, 2)
        Measured (u, v) of each point in the new frame, pixels.
    constraints : sequence of SiteConstraint
        Geometric constraints (eq. 8), weights relative to the pixel block (eq. 9).
    options : FitOptions

    Returns
    -------
    FitResult
    """
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    if len(targets) != len(points):
        raise GeoTrackError(
            f"targets must have shape ({len(points)}, 2), one per model point; got {targets.shape}"
        )
    q = np.asarray(qpos, dtype=float)
    # Sorted by body, the tracker's rows and point transforms run one product per body.
    order = np.argsort(points.body, kind="stable")
    points, targets = points.subset(order), targets[order]
    done = 0
    ok = True
    for it in range(options.iterations):
        xpos, xmat, jacp, jacr = body.body_jacobians(q)
        world = points.world(xpos, xmat)
        cam = camera.to_camera(world)
        front = cam[:, 2] > 1e-6
        if not front.any() and not constraints:
            ok = False
            break
        cam, world, bodies, tgt = cam[front], world[front], points.body[front], targets[front]
        # Rows interleaved (u_0, v_0, u_1, v_1, ...) keep the points sorted by body.
        P = camera.projection_jacobian(cam).reshape(-1, 3)  # (2N, 3) pixels per metre
        A = pixel_rows(
            P, camera.R, np.repeat(bodies, 2), np.repeat(world, 2, axis=0), xpos, jacp, jacr
        )
        res = tgt - camera.project_camera(cam)
        r = res.reshape(-1)
        rho = None
        if options.robust == "huber" and it > 0:
            rho = np.repeat(_huber(np.hypot(res[:, 0], res[:, 1]), options.huber_px), 2)
        C, c, w = constraint_rows(body, q, constraints)
        dq, _ = solve_stacked(A, r, rho, C, c, w, damping=options.damping)
        done = it + 1
        if not np.all(np.isfinite(dq)):
            ok = False
            break
        q = body.integrate(q, dq)
        if np.max(np.abs(dq), initial=0.0) < options.tolerance:
            break
    residuals = np.empty(len(points))
    if len(points):
        residuals[order] = np.linalg.norm(targets - project_points(body, camera, q, points), axis=1)
    return FitResult(q, done, residuals, ok)
