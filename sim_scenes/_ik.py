"""Inverse kinematics that puts named sites exactly on geometric loci.

Given a reference pose ``q_ref`` (from a scene's key trajectories) and constraints
``site ∈ locus``, find the pose nearest to ``q_ref`` (in the tangent space of the joints that
may move) with every constraint residual ``<= tol`` metres and every hinge in its range:

    stage 1:  min_x |W Δ(q_ref, q(x))|²  s.t.  c(q(x)) = 0,  lo <= x <= hi
              (sequential quadratic programming: each step solves the KKT system of the
              linearised problem; variables that would leave their range are held at it)
    stage 2:  min_x |c(q(x))|²  from the stage-1 solution (trust-region polish)

with ``q(x) = q_init ⊕ x`` (mj_integratePos), ``W`` a diagonal of per-joint weights (1 unless
given: a heavier joint keeps closer to its reference), bounds from the joint limits, and analytic
Jacobians from MuJoCo site Jacobians (``mj_jacSite``). Residuals per constraint type:
surfaces give their signed distance, a Curve two, a FixedPoint three; an optional
"flat" condition ``(R_site a)·n = 0`` keeps a site axis ``a`` parallel to a plane of normal
``n`` (the skier's skis lying flat on the slope).
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Sequence
from dataclasses import dataclass

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.surfaces import Curve, FixedPoint, SiteConstraint  # noqa: E402

__all__ = ["IKStatus", "IKResult", "Flat", "solve_ik"]

log = logging.getLogger(__name__)

_SQP_ITERATIONS = 50
_SQP_STEP_TOL = 1e-10  # rad or m


class IKStatus(enum.Enum):
    CONVERGED = "every constraint residual <= tol"
    NOT_CONVERGED = "a constraint residual is above tol (unreachable within joint limits?)"


@dataclass(frozen=True)
class Flat:
    """Keep the site's local axis ``axis`` (3,) perpendicular to the world ``normal`` (3,)."""

    site: str
    axis: tuple
    normal: tuple


@dataclass(frozen=True)
class IKResult:
    """qpos (nq,), the largest constraint residual (metres, or dimensionless for Flat),
    status, and function evaluations of both stages."""

    qpos: np.ndarray
    max_residual: float
    status: IKStatus
    evaluations: int


class _Problem:
    def __init__(self, model, q_init, q_ref, constraints, flats, joints, weights=None):
        self.model = model
        self.data = mujoco.MjData(model)
        self.q_init = q_init
        self.q_ref = q_ref
        self.constraints = constraints
        self.flats = flats
        dofs, lo, hi, w = [], [], [], []
        for name in joints:
            try:
                j = model.joint(name)
            except KeyError as err:
                known = [model.joint(i).name for i in range(model.njnt)]
                raise GeoTrackError(
                    f"IK joint {name!r} is not in the model; known: {known}"
                ) from err
            jtype = mujoco.mjtJoint(j.type[0])
            ndof = {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}.get(jtype, 1)
            dofs.extend(range(j.dofadr[0], j.dofadr[0] + ndof))
            w.extend([float((weights or {}).get(name, 1.0))] * ndof)
            if ndof == 1 and j.limited[0]:
                q0 = q_init[j.qposadr[0]]
                lo.append(j.range[0] - q0)
                hi.append(j.range[1] - q0)
            else:
                lo.extend([-np.inf] * ndof)
                hi.extend([np.inf] * ndof)
        self.dofs = np.asarray(dofs, dtype=int)
        self.bounds = (np.asarray(lo), np.asarray(hi))
        self.weights2 = np.square(w) if weights else None  # None: the unweighted problem
        self.site_ids = [model.site(c.site).id for c in constraints]
        self.flat_ids = [model.site(f.site).id for f in flats]
        self._key = None

    def qpos(self, x):
        v = np.zeros(self.model.nv)
        v[self.dofs] = x
        q = self.q_init.copy()
        mujoco.mj_integratePos(self.model, q, v, 1.0)
        return q

    def _forward(self, x):
        key = x.tobytes()
        if key != self._key:
            self.data.qpos[:] = self.qpos(x)
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            self._key = key

    def constraint(self, x):
        self._forward(x)
        res = []
        for c, sid in zip(self.constraints, self.site_ids, strict=True):
            p = self.data.site_xpos[sid][None]
            res.extend(_locus_residual(c.surface, p))
        for f, sid in zip(self.flats, self.flat_ids, strict=True):
            a = self.data.site_xmat[sid].reshape(3, 3) @ np.asarray(f.axis, float)
            res.append(a @ np.asarray(f.normal, float))
        return np.asarray(res)

    def constraint_jac(self, x):
        self._forward(x)
        m, d = self.model, self.data
        rows = []
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for c, sid in zip(self.constraints, self.site_ids, strict=True):
            mujoco.mj_jacSite(m, d, jacp, jacr, sid)
            p = d.site_xpos[sid][None]
            for g in _locus_gradients(c.surface, p):
                rows.append(g @ jacp[:, self.dofs])
        for f, sid in zip(self.flats, self.flat_ids, strict=True):
            mujoco.mj_jacSite(m, d, jacp, jacr, sid)
            a = d.site_xmat[sid].reshape(3, 3) @ np.asarray(f.axis, float)
            rows.append(np.cross(a, np.asarray(f.normal, float)) @ jacr[:, self.dofs])
        return np.asarray(rows)

    def regulariser(self, x):
        v = np.zeros(self.model.nv)
        mujoco.mj_differentiatePos(self.model, v, 1.0, self.q_ref, self.qpos(x))
        return v[self.dofs]


def _locus_residual(locus, p):
    if isinstance(locus, FixedPoint):
        return list(p[0] - locus.point)
    if isinstance(locus, Curve):
        return [locus.a.signed_distance(p)[0], locus.b.signed_distance(p)[0]]
    return [locus.signed_distance(p)[0]]


def _locus_gradients(locus, p):
    if isinstance(locus, FixedPoint):
        return list(np.eye(3))
    if isinstance(locus, Curve):
        return [locus.a.tangent_plane(p)[0][0], locus.b.tangent_plane(p)[0][0]]
    return [locus.tangent_plane(p)[0][0]]


def _sqp(prob: _Problem, x: np.ndarray) -> tuple[np.ndarray, int]:
    """Stage 1: equality-constrained least squares with an active set for the bounds."""
    lo, hi = prob.bounds
    n = len(x)
    for it in range(1, _SQP_ITERATIONS + 1):
        r, c, J = prob.regulariser(x), prob.constraint(x), prob.constraint_jac(x)
        fixed = np.zeros(n, dtype=bool)
        target = np.zeros(n)
        for _ in range(n):
            free = ~fixed
            dx = target.copy()
            # min |W (r + dx)|² s.t. c + J dx = 0 over the free variables (KKT system)
            Jf = J[:, free]
            k = len(c)
            if prob.weights2 is None:
                top, r_free = np.eye(free.sum()), r[free]
            else:
                top, r_free = np.diag(prob.weights2[free]), prob.weights2[free] * r[free]
            kkt = np.block([[top, Jf.T], [Jf, np.zeros((k, k))]])
            rhs = np.concatenate([-r_free, -c - J[:, fixed] @ target[fixed]])
            dx[free] = np.linalg.lstsq(kkt, rhs, rcond=None)[0][: free.sum()]
            new = x + dx
            out = free & ((new < lo) | (new > hi))
            if not out.any():
                break
            fixed |= out
            target[out] = np.clip(new[out], lo[out], hi[out]) - x[out]
        x = np.clip(x + dx, lo, hi)
        if np.max(np.abs(dx), initial=0.0) < _SQP_STEP_TOL:
            return x, it
    return x, _SQP_ITERATIONS


def solve_ik(
    model: mujoco.MjModel,
    q_ref: np.ndarray,
    constraints: Sequence[SiteConstraint],
    *,
    joints: Sequence[str],
    flats: Sequence[Flat] = (),
    q_init: np.ndarray | None = None,
    tol: float = 1e-9,
    weights: dict | None = None,
) -> IKResult:
    """Pose nearest ``q_ref`` (nq,) that satisfies ``constraints`` and ``flats``.

    Parameters
    ----------
    model : mujoco.MjModel
        The body model; sites named by the constraints must exist.
    q_ref : ndarray of shape (nq,)
        Desired pose; joints not in ``joints`` keep its values.
    constraints : sequence of geotrack.SiteConstraint
        Site-on-locus conditions (world frame, metres). Weights are ignored: all are exact.
    joints : sequence of str
        Joints the solver may move (a free joint moves in all 6 DOF).
    flats : sequence of Flat
        Site axes to keep parallel to planes.
    q_init : ndarray of shape (nq,), optional
        Starting values of ``joints`` (e.g. the previous frame's solution); default ``q_ref``.
    tol : float
        Largest acceptable residual, metres.
    weights : dict of str -> float, optional
        Weight of a joint's distance from ``q_ref`` (every DOF of a free joint alike;
        metres and radians); joints not named weigh 1.
    """
    q_ref = np.asarray(q_ref, dtype=float)
    if q_ref.shape != (model.nq,):
        raise GeoTrackError(f"q_ref must have shape ({model.nq},); got {q_ref.shape}")
    known = [model.joint(i).name for i in range(model.njnt)]
    unknown = [j for j in joints if j not in known]
    if unknown:
        raise GeoTrackError(f"IK joints {unknown} are not in the model; known: {known}")
    start = q_ref.copy()
    if q_init is not None:
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (model.nq,):
            raise GeoTrackError(f"q_init must have shape ({model.nq},); got {q_init.shape}")
        for name in joints:
            a = model.joint(name).qposadr[0]
            width = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}.get(
                mujoco.mjtJoint(model.joint(name).type[0]), 1
            )
            start[a : a + width] = q_init[a : a + width]
    q_init = start
    for c in constraints:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, c.site) < 0:
            raise GeoTrackError(f"IK constraint site {c.site!r} is not in the model")
    # Start inside the joint limits so the bounds below contain x = 0.
    for j in range(model.njnt):
        if model.jnt_limited[j] and model.jnt_type[j] in (
            mujoco.mjtJoint.mjJNT_HINGE,
            mujoco.mjtJoint.mjJNT_SLIDE,
        ):
            a = model.jnt_qposadr[j]
            q_init[a] = np.clip(q_init[a], *model.jnt_range[j])
    bad = {k: v for k, v in (weights or {}).items() if k not in joints or not v > 0}
    if bad:
        raise GeoTrackError(f"IK weights {bad} must be > 0 and name joints in {list(joints)}")
    prob = _Problem(model, q_init, q_ref, list(constraints), list(flats), list(joints), weights)
    x0 = np.zeros(len(prob.dofs))

    x, sqp_iters = _sqp(prob, x0)
    hard = least_squares(
        prob.constraint,
        x,
        jac=prob.constraint_jac,
        bounds=prob.bounds,
        method="trf",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=100,
    )
    worst = float(np.max(np.abs(prob.constraint(hard.x)), initial=0.0))
    status = IKStatus.CONVERGED if worst <= tol else IKStatus.NOT_CONVERGED
    if status is IKStatus.NOT_CONVERGED:
        log.warning("IK did not converge: largest residual %.3g > tol %.3g", worst, tol)
    return IKResult(prob.qpos(hard.x), worst, status, sqp_iters + hard.nfev)
