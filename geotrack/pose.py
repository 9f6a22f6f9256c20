"""The first pose from a handful of clicked points: reprojection least squares.

Given image positions ``(u_i, v_i)`` of named sites or bodies (a body's point is its frame
origin, the joint centre), :func:`initial_pose` finds the pose of the tracked joints that
projects them there,

    min_q  Σ_i ‖π(R p_i(q) + t) − (u_i, v_i)‖²  +  λ² ‖q ⊖ q_guess‖²,

with ``scipy.optimize.least_squares`` (trust-region reflective, joint limits as bounds)
and the analytic Jacobian ``∂π/∂x_cam · R · J_i(q)`` from MuJoCo's site and body
Jacobians (``BodyModel.site_jacobians``, ``body_jacobians``). The variables are a
velocity-space step from the current linearisation point (``q = q_c ⊕ x``,
``mj_integratePos``), re-centred a few times so that the Jacobian is exact at the solution
for free and ball joints too. The small ``λ`` (1e-3 px per radian or metre) only picks,
among poses the points cannot tell apart, the one nearest to ``q_guess``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.validation import check_camera, check_model

__all__ = ["InitialPose", "initial_pose"]

log = logging.getLogger("geotrack")


@dataclass(frozen=True)
class InitialPose:
    """Result of :func:`initial_pose`.

    Attributes
    ----------
    qpos : ndarray of shape (nq,)
    residual_px : float
        RMS reprojection error over the keypoints, pixels.
    residuals_px : dict of str -> float
        Reprojection error of each keypoint, pixels (find a mis-clicked point here).
    success : bool
        The solver converged (``least_squares`` status > 0).
    message : str
    """

    qpos: np.ndarray
    residual_px: float
    residuals_px: dict
    success: bool
    message: str


def initial_pose(
    camera: Camera,
    model: BodyModel,
    keypoints: Mapping[str, tuple[float, float]],
    q_guess=None,
    *,
    prior_px: float = 1e-3,
    recentre: int = 3,
) -> InitialPose:
    """The pose whose sites/bodies project onto ``keypoints`` (module docstring).

    Parameters
    ----------
    camera : Camera
        Pinhole camera (for a distorted camera pass ``camera.pinhole()`` and keypoints
        mapped by ``camera.undistort_pixels``).
    model : BodyModel
        Only its tracked joints move.
    keypoints : mapping of str -> (u, v)
        Pixel positions of named sites or bodies.
    q_guess : ndarray of shape (nq,), optional
        Starting pose (default the model's ``qpos0``); untracked joints keep its values.
    prior_px : float
        λ, pixels per radian or metre of distance from ``q_guess`` (tie-breaker only).
    recentre : int
        Solves, each from the previous solution (≥ 1).

    Returns
    -------
    InitialPose
    """
    check_camera(camera)
    check_model(model)
    if camera.distorted:
        raise GeoTrackError(
            "initial_pose needs a pinhole camera: pass camera.pinhole() and keypoints "
            "mapped by camera.undistort_pixels(...)"
        )
    if not isinstance(keypoints, Mapping) or not keypoints:
        raise GeoTrackError("keypoints must be a non-empty mapping {site or body name: (u, v)}")
    names = list(keypoints)
    uv = np.asarray([keypoints[n] for n in names], dtype=float)
    if uv.shape != (len(names), 2) or not np.all(np.isfinite(uv)):
        raise GeoTrackError("keypoints must map names to finite (u, v) pixel pairs")
    kinds = []
    for n in names:
        if n in model.site_names:
            kinds.append(("site", model.site_names.index(n)))
        elif n in model.body_names:
            kinds.append(("body", model.body_names.index(n) + 1))
        else:
            raise GeoTrackError(
                f"keypoint {n!r} is neither a site nor a body; sites {model.site_names}, "
                f"bodies {model.body_names}"
            )
    if not (np.isfinite(prior_px) and prior_px > 0):
        raise GeoTrackError(f"prior_px must be > 0; got {prior_px!r}")
    if not (isinstance(recentre, int) and recentre >= 1):
        raise GeoTrackError(f"recentre must be an int >= 1; got {recentre!r}")
    if 2 * len(names) < model.n_dofs:
        log.warning(
            "initial_pose: %d points give %d equations for %d tracked degrees of freedom; "
            "the rest of the pose stays near q_guess",
            len(names),
            2 * len(names),
            model.n_dofs,
        )
    q_guess = np.array(model.model.qpos0 if q_guess is None else q_guess, dtype=float)
    q_guess = model.clip(model.check_qpos(q_guess, "q_guess"))
    problem = _Reprojection(camera, model, kinds, uv, q_guess, prior_px)
    q = q_guess
    for _ in range(recentre):
        q, sol = problem.solve(q)
    r = problem.pixel_residuals(q)
    per = np.linalg.norm(r.reshape(-1, 2), axis=1)
    return InitialPose(
        qpos=q,
        residual_px=float(np.sqrt(np.mean(per**2))),
        residuals_px={n: float(e) for n, e in zip(names, per, strict=True)},
        success=bool(sol.status > 0),
        message=str(sol.message),
    )


class _Reprojection:
    """Residuals and Jacobian of the reprojection problem around a centre pose."""

    def __init__(self, camera, model, kinds, uv, q_guess, prior_px):
        self.camera, self.model, self.kinds = camera, model, kinds
        self.uv = uv.reshape(-1)
        self.q_guess = q_guess
        self.prior = prior_px
        self.is_site = np.array([kind == "site" for kind, _ in kinds])
        self.sites = [model.site_names[i] for kind, i in kinds if kind == "site"]
        self.bodies = [i for kind, i in kinds if kind == "body"]

    def _points(self, q):
        """World positions (k, 3) and Jacobians (k, 3, n_dofs) of the keypoints at q."""
        m = self.model
        p = np.empty((len(self.kinds), 3))
        J = np.empty((len(self.kinds), 3, m.n_dofs))
        if self.sites:
            p[self.is_site], J[self.is_site] = m.site_jacobians(q, self.sites)
        if self.bodies:
            xpos, _, jacp, _ = m.body_jacobians(q)
            p[~self.is_site], J[~self.is_site] = xpos[self.bodies], jacp[self.bodies]
        return p, J

    def pixel_residuals(self, q) -> np.ndarray:
        p, _ = self._points(q)
        return self.camera.project(p).reshape(-1) - self.uv

    def solve(self, centre):
        m = self.model
        # the prior pulls towards q_guess; its linearisation at the centre
        prior0 = m.difference(centre, self.q_guess)

        def pose(x):
            return m.integrate(centre, x)

        def fun(x):
            q = pose(x)
            p, _ = self._points(q)
            pc = self.camera.to_camera(p)
            uv = self.camera.project_camera(pc)
            # a point behind the camera pushes forward instead of projecting through
            behind = pc[:, 2] <= 1e-6
            uv[behind] = 1e6
            r = uv.reshape(-1) - self.uv
            return np.concatenate([r, self.prior * (prior0 + x)])

        def jac(x):
            q = pose(x)
            p, J = self._points(q)
            pc = self.camera.to_camera(p)
            pc[:, 2] = np.maximum(pc[:, 2], 1e-6)
            A = self.camera.projection_jacobian(pc) @ self.camera.R @ J  # (k, 2, n_dofs)
            return np.vstack([A.reshape(-1, m.n_dofs), self.prior * np.eye(m.n_dofs)])

        lo, hi = m.step_bounds(centre)
        # least_squares wants a strictly feasible start: nudge a joint on its limit inside
        lo = np.where(lo >= 0, -1e-12, lo)
        hi = np.where(hi <= 0, 1e-12, hi)
        sol = least_squares(
            fun, np.zeros(m.n_dofs), jac=jac, bounds=(lo, hi), method="trf", x_scale="jac"
        )
        return pose(sol.x), sol
