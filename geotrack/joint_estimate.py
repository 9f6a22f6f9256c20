"""Joint estimation of the motion and a shared constraint surface (paper, section 3).

The unknowns are the poses ``q_t`` of every frame and the parameters ``θ`` of one surface
shared by all frames. The objective, in the tracker's units (every term divided by the
frame's pixel-block scale ``s_t²``, see :mod:`geotrack.fusion`), is

    F(θ) = Σ_t min_{q_t} [ E_t(q_t) + w² |e(p_t(q_t), θ)|² ]  +  a w² |e(p_0, θ)|²

with ``E_t`` the image residual of the eq. (4) rows of frame t, ``e`` the signed distances
of the constrained sites from the surface (one per surface; two for a circle, the
cylinder and the plane) and ``w`` the constraint weight: the constraint as soft rows on the
shared parameters. Frame 0's pose is given, so its sites enter with no pose to move and a
weight ``a`` (the anchor). The problem is block-arrow: each pose block couples only with
the surface block.

**How it is solved.** The inner minimisations over ``q_t`` are the tracker's constrained
solves (eq. 9): one tracking run with the surface ``θ`` gives every ``q_t(θ)``. The outer
problem in ``θ`` is solved by Gauss–Newton on the surface block after eliminating the pose
blocks (the Schur complement):

- **Gradient (exact).** At the tracker's optimum the image and constraint forces balance,
  so by the envelope theorem ``∇F = Σ_t w² E_tᵀ e_t (+ anchor)``, with ``E_t = ∂e/∂θ`` at
  the tracked site positions: it needs only the constrained track.
- **Curvature (Schur complement).** Linearising the image term of frame t about ``q_t`` as
  ``½ δᵀ M_t δ`` (``M_t = AᵀA / ‖A‖²_F``, the normalised pixel normal matrix at the tracked
  pose) and the constraint as ``e + C_t δ + E_t Δθ`` (``C_t = nᵀ J``, eq. 8), eliminating
  ``δ`` leaves ``S = Σ_t E_tᵀ P_t E_t``, ``P_t = w² I − w⁴ C_t H_t⁻¹ C_tᵀ =
  (w⁻² I + C_t M_t⁻¹ C_tᵀ)⁻¹``, ``H_t = M_t + w² C_tᵀ C_t``. A frame whose image pins the
  site along the surface normal (small ``C M⁻¹ Cᵀ``) counts fully; one that hardly sees it
  (depth) counts little.

The alternation of :mod:`geotrack.estimate` (track, refit the surface to the trajectory)
takes the same gradient but the curvature ``Σ_t w² E_tᵀ E_t``, as if the poses did not
respond to the surface: its steps are too short by the factor ``1 + w² C M⁻¹ Cᵀ``, which
is why it crawls (measured on the door, seed 7: the hinge 81 → 63 mm off over ten rounds,
each still "improving"). The Schur step is a Newton step of the true objective.

**Steps.** Each run takes the Gauss–Newton step of the surface block, shortened to at most
``max_step`` (:func:`solve_joint` with ``line_search=False``, the default of
:class:`geotrack.estimate.EstimateOptions`). Before, the step length along each Newton
direction was chosen by a line search with the photometric residual of the constrained run
as merit, because the image term is not quadratic over centimetres (the per-body key
frames are taken at the run's own poses). Measured on the door's dev seeds 0–9 (640x480,
one camera), the photometric residual is the worse guide: the line search stopped with the
hinge axis 1.1–65 mm off (median 24 mm), often with a Newton step of 4–9 mm still asked for,
while plain steps from the same start reach 1–10 mm (median 3.1 mm); on seed 9 a circle
22 mm off scored 8 % lower than one 4 mm off. ``line_search=True`` keeps the earlier
iteration. From the second step on, the step's part along the last move is lengthened
by the secant of the last two Newton steps (:func:`secant_step`, at most ``secant_max``
times): the tracked poses are not the inner minimum the Schur complement assumes, so on
door-full every step fell short (docs/section3.md, "The secant"). After that iteration,
:class:`geotrack.estimate.EstimateOptions` ``refine_runs`` takes steps whose terms are the
mean of a forward and a backward run (``joint_terms(more=...)``): the tracker lags its
motion where the image sees the site poorly, and the lag changes sign with the direction
of time.

**Stopping and choice.** The iteration stops when the Newton step falls below ``tol``
(metres, angles times the trajectory's extent) or after ``max_rounds`` runs (with the line
search also when a cycle no longer lowers the merit). The surface returned is chosen among
the evaluated ones by :class:`geotrack.estimate.EstimateOptions` ``criterion``: by default
the run with the smallest Newton step (the nearest to the objective's stationary point),
not the trajectory-to-surface distance.

**Uncertainty.** ``S`` is the normal matrix of the shared block; the covariance reported is
``σ̂² S⁻¹`` with ``σ̂²`` the profile's residual per degree of freedom. It treats the
residuals as independent; a track's errors are correlated over frames, so it is a lower
bound (measured: see docs/section3.md).

Nothing here reads ground truth.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.fitting import _basis
from geotrack.gradients import brightness, inside, sample, smooth, spatial_gradients
from geotrack.rows import gradient_vectors, pixel_rows
from geotrack.surfaces import Curve, Cylinder, Plane, Sphere, _unit
from geotrack.visibility import ModelRenderer, eroded_labels

__all__ = [
    "Chart",
    "chart_for",
    "image_information",
    "JointTerms",
    "joint_terms",
    "anchor_projection",
    "JointEvaluation",
    "newton_length",
    "secant_step",
    "solve_joint",
]


# -- charts: the surface parameters ---------------------------------------------------------
def _tilt(n0, e1, e2, a, b) -> np.ndarray:
    n = n0 + a * e1 + b * e2
    return n / np.linalg.norm(n)


class Chart:
    """Local coordinates ``x`` (k,) of a family's surfaces about a reference surface
    (``x = 0``). Lengths are metres; direction coordinates are tangent-plane offsets of a
    unit vector (radians to first order).

    Attributes
    ----------
    names : tuple of str
        One name per coordinate.
    angular : ndarray of shape (k,), bool
        Coordinates that are directions (scaled by the trajectory's extent when compared
        with lengths).
    """

    names: tuple[str, ...] = ()

    def __init__(self):
        self.k = len(self.names)
        self.angular = np.array([n.startswith("tilt") for n in self.names])

    def surface(self, x):
        raise NotImplementedError

    def residuals(self, points, x) -> np.ndarray:
        """Signed distances (N, m) of points (N, 3) from ``surface(x)``: m = 2 for a
        circle (cylinder, plane), else 1."""
        s = self.surface(x)
        parts = (s.a, s.b) if isinstance(s, Curve) else (s,)
        return np.stack([p.signed_distance(points) for p in parts], axis=1)

    def jacobian(self, points, x, eps: float = 1e-6) -> np.ndarray:
        """``∂ residuals / ∂ x`` (N, m, k), central differences."""
        cols = []
        for j in range(self.k):
            h = np.zeros(self.k)
            h[j] = eps
            cols.append((self.residuals(points, x + h) - self.residuals(points, x - h)) / (2 * eps))
        return np.stack(cols, axis=2)


class _PlaneChart(Chart):
    def __init__(self, plane: Plane, direction=None):
        self.n0, self.d0 = plane.normal, plane.offset
        self.fixed = direction is not None
        self.names = ("offset",) if self.fixed else ("tilt_1", "tilt_2", "offset")
        self.e1, self.e2 = _basis(self.n0)
        super().__init__()

    def surface(self, x):
        if self.fixed:
            return Plane(self.n0, self.d0 + x[0])
        return Plane(_tilt(self.n0, self.e1, self.e2, x[0], x[1]), self.d0 + x[2])


class _SphereChart(Chart):
    names = ("center_x", "center_y", "center_z", "radius")

    def __init__(self, sphere: Sphere):
        self.c0, self.r0 = sphere.center, sphere.radius
        super().__init__()

    def surface(self, x):
        return Sphere(self.c0 + x[:3], abs(self.r0 + x[3]))


class _CylinderChart(Chart):
    names = ("tilt_1", "tilt_2", "axis_1", "axis_2", "radius")

    def __init__(self, cylinder: Cylinder):
        self.a0, self.p0, self.r0 = cylinder.axis, cylinder.point, cylinder.radius
        self.e1, self.e2 = _basis(self.a0)
        super().__init__()

    def surface(self, x):
        a = _tilt(self.a0, self.e1, self.e2, x[0], x[1])
        return Cylinder(self.p0 + x[2] * self.e1 + x[3] * self.e2, a, abs(self.r0 + x[4]))


class _CircleChart(Chart):
    """Circle = Curve(Cylinder(c, n, r), Plane(n, nᵀc)): centre in the plane (2), height
    (1), radius (1), and the normal's tilt (2) unless it is known."""

    def __init__(self, curve: Curve, direction=None):
        cyl, plane = curve.a, curve.b
        self.n0 = cyl.axis if direction is None else _unit(direction, "direction")
        self.fixed = direction is not None
        self.e1, self.e2 = _basis(self.n0)
        self.c0 = cyl.point - (cyl.point @ self.n0) * self.n0  # in-plane part
        self.h0, self.r0 = float(plane.offset * (plane.normal @ self.n0)), cyl.radius
        names = ("center_1", "center_2", "height", "radius")
        self.names = names if self.fixed else (*names, "tilt_1", "tilt_2")
        super().__init__()

    def surface(self, x):
        c = self.c0 + x[0] * self.e1 + x[1] * self.e2 + (self.h0 + x[2]) * self.n0
        n = self.n0 if self.fixed else _tilt(self.n0, self.e1, self.e2, x[4], x[5])
        return Curve(Cylinder(c, n, abs(self.r0 + x[3])), Plane.through(c, n))


def chart_for(surface, family: str, direction=None) -> Chart:
    """The chart of ``family`` about ``surface`` (its parameters are ``x = 0``).

    ``direction`` (a known normal of a plane or of a circle's plane) is held fixed; a
    cylinder's axis is always estimated.
    """
    if family == "plane":
        return _PlaneChart(surface, direction)
    if family == "sphere":
        return _SphereChart(surface)
    if family == "cylinder":
        return _CylinderChart(surface)
    if family == "circle":
        return _CircleChart(surface, direction)
    raise GeoTrackError(f"no chart for family {family!r}")


# -- the image side: normalised pixel normal matrices ---------------------------------------
def image_information(frames, camera, model: BodyModel, qpos, options) -> np.ndarray:
    """Normalised pixel normal matrices ``AᵀA / ‖A‖²_F`` (T, n_dofs, n_dofs) of the eq. (4)
    rows of each frame at the pose ``qpos[t]``.

    The rows are built as the tracker builds them (model points from a segmentation +
    depth render at the pose, eroded by ``options.erosion_px``, thinned on a grid to about
    ``options.max_points`` with at least ``options.min_body_points`` per body; image
    gradients of the frame smoothed by ``options.smoothing_sigma``), at full resolution and
    with unit robust weights. Divided by the Frobenius norm of the pixel block, as the
    tracker scales its constraint rows, so ``M`` and ``w² CᵀC`` share units. Frames where
    the model covers no pixel get a zero matrix.

    Several cameras (``camera`` a sequence of Cameras, ``frames`` one clip per camera): the
    views' rows are stacked as in the tracker's solve, ``M = Σ_v A_vᵀA_v / Σ_v ‖A_v‖²_F``.
    """
    if isinstance(camera, Camera):
        views = [(np.asarray(frames), camera)]
    else:
        cameras = tuple(camera)
        if not isinstance(frames, list | tuple) or len(frames) != len(cameras):
            got = f"{len(frames)} clips" if isinstance(frames, list | tuple) else "one array"
            raise GeoTrackError(
                f"with {len(cameras)} cameras frames must be a list of {len(cameras)} clips, "
                f"one per camera; got {got}"
            )
        views = [(np.asarray(f), c) for f, c in zip(frames, cameras, strict=True)]
    out = None
    for clip, cam in views:
        M = _pixel_normals(clip, cam, model, qpos, options)
        out = M if out is None else out + M
    for t in range(len(out)):
        tr = np.trace(out[t])
        if tr > 0:
            out[t] = out[t] / tr
    return out


def _pixel_normals(frames, camera: Camera, model: BodyModel, qpos, options) -> np.ndarray:
    """``AᵀA`` (T, n_dofs, n_dofs) of one camera's eq. (4) rows (:func:`image_information`)."""
    n = model.n_dofs
    out = np.zeros((len(qpos), n, n))
    renderer = ModelRenderer(model, camera)
    bodies_of = model.model.geom_bodyid
    try:
        for t, q in enumerate(qpos):
            geom, depth = renderer.geoms_and_depth(q)
            keep = eroded_labels(geom, options.erosion_px)
            v, u = np.nonzero(keep)
            if len(v) == 0:
                continue
            b = bodies_of[geom[v, u]].astype(int)
            grid = max(options.point_stride, int(np.ceil(np.sqrt(len(v) / options.max_points))))
            counts = np.bincount(b)
            spacing = np.full(len(counts), grid)
            if options.min_body_points > 0:
                fit = np.floor(np.sqrt(counts / options.min_body_points)).astype(int)
                spacing = np.clip(fit, 1, grid)
            sel = (u % spacing[b] == 0) & (v % spacing[b] == 0)
            v, u, b = v[sel], u[sel], b[sel]
            order = np.argsort(b, kind="stable")
            v, u, b = v[order], u[order], b[order]
            uv = np.stack([u, v], 1).astype(float)
            pc = camera.backproject(uv, depth[v, u].astype(float))
            pw = (pc - camera.t) @ camera.R
            image = smooth(brightness(frames[t]), options.smoothing_sigma)
            ex, ey = spatial_gradients(image)
            ok = inside(uv, camera.width, camera.height)
            s = sample(np.dstack([ex, ey]), uv) * ok[:, None]
            G = gradient_vectors(camera, pc, s[:, 0], s[:, 1])
            xpos, _, jacp, jacr = model.body_jacobians(q)
            A = pixel_rows(G, camera.R, b, pw, xpos, jacp, jacr)
            out[t] = A.T @ A
    finally:
        renderer.close()
    return out


# -- the shared block ---------------------------------------------------------------------
@dataclass(frozen=True)
class JointTerms:
    """The surface block of the joint problem at one constrained track.

    Attributes
    ----------
    gradient : ndarray of shape (k,)
        ``∇F`` in the chart's coordinates (frames and a soft anchor).
    schur : ndarray of shape (k, k)
        ``S``, the surface block after eliminating the poses: the normal matrix of the
        shared parameters (frames and a soft anchor).
    newton : ndarray of shape (k,)
        The Gauss–Newton step of the surface parameters: ``−S⁻¹ ∇F``, or with a hard
        anchor the step that puts frame 0's sites on the surface and minimises the
        quadratic model in the remaining directions.
    basis : ndarray of shape (k, k')
        Directions the data estimate (the null space of the anchor rows when the anchor is
        hard, else the identity).
    chi2 : float
        The profile's residual ``Σ_t w² eᵀ(I + w² C M⁻¹ Cᵀ) e`` (the image-implied
        distances, weighted as in ``S``).
    dof : int
        Rows minus estimated parameters.
    n_frames : int
        Frames used (frames the ``usable`` test rejects are left out).
    """

    gradient: np.ndarray
    schur: np.ndarray
    newton: np.ndarray
    basis: np.ndarray
    chi2: float
    dof: int
    n_frames: int

    @property
    def covariance(self) -> np.ndarray:
        """``σ̂² Z (Zᵀ S Z)⁻¹ Zᵀ`` (k, k), ``σ̂² = chi2 / dof``, Z = ``basis``: the
        covariance of the parameters if the residuals were independent (module doc)."""
        Z = self.basis
        sigma2 = self.chi2 / max(self.dof, 1)
        return sigma2 * Z @ np.linalg.pinv(Z.T @ self.schur @ Z) @ Z.T


def _active_dofs(model: BodyModel, active_limits) -> np.ndarray:
    """(n_dofs,) bool: dofs of the joints a solve held on a limit."""
    mask = np.zeros(model.n_dofs, bool)
    if not active_limits:
        return mask
    jnt = np.asarray(model.model.dof_jntid)[model.dof_indices]
    names = np.array([model.joint_names[j] for j in jnt])
    return np.isin(names, list(active_limits))


def _solve(S, g) -> np.ndarray:
    try:
        return np.linalg.solve(S, g)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(S, g, rcond=None)[0]


def anchor_projection(E0: np.ndarray, e0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-norm step that zeroes the linearised anchor rows ``e0 + E0 d`` and an
    orthonormal basis (k, k') of the directions that leave them unchanged."""
    u, sv, vt = np.linalg.svd(E0, full_matrices=True)
    rank = int(np.sum(sv > 1e-9 * max(sv.max(initial=0.0), 1e-300)))
    d = -vt[:rank].T @ ((u[:, :rank].T @ e0) / sv[:rank])
    return d, vt[rank:].T


def _frame_sums(chart, x, model, track, sites, information, weight, damping, usable):
    """One run's frame sums for :func:`joint_terms`: gradient, Schur complement, chi2,
    rows and frames used, over frames 1.. (frame 0 is the anchor's)."""
    w2 = weight**2
    k = chart.k
    g = np.zeros(k)
    S = np.zeros((k, k))
    chi2, rows, used = 0.0, 0, 0
    surface = chart.surface(x)
    for t in range(1, len(track.qpos)):
        diag = track.diagnostics[t]
        if usable is not None and not usable(diag):
            continue
        p, jac = model.site_jacobians(track.qpos[t], sites)
        e = chart.residuals(p, x).reshape(-1)
        E = chart.jacobian(p, x).reshape(-1, k)
        A, _ = surface.linear_rows(p)  # (n_sites, m, 3): the rows of eq. (8)
        C = np.einsum("smi,sin->smn", A, jac).reshape(-1, model.n_dofs)
        free = ~_active_dofs(model, diag.active_limits)
        C = C[:, free]
        M = information[t][np.ix_(free, free)]
        nf = int(free.sum())
        H = M + w2 * C.T @ C
        mu = damping * np.trace(H) / max(nf, 1)
        try:
            X = scipy.linalg.cho_solve(scipy.linalg.cho_factor(H + mu * np.eye(nf)), C.T)
            Y = scipy.linalg.cho_solve(scipy.linalg.cho_factor(M + mu * np.eye(nf)), C.T)
        except (np.linalg.LinAlgError, ValueError):
            continue
        P = w2 * np.eye(len(e)) - w2 * w2 * C @ X
        g += w2 * E.T @ e
        S += E.T @ P @ E
        chi2 += w2 * float(e @ (e + w2 * (C @ Y) @ e))
        rows += len(e)
        used += 1
    return g, S, chi2, rows, used


def joint_terms(
    chart: Chart,
    x: np.ndarray,
    model: BodyModel,
    q0,
    track,
    sites,
    information: np.ndarray,
    weight: float,
    *,
    anchor: float,
    damping: float,
    usable: Callable | None = None,
    more=(),
) -> JointTerms:
    """Gradient, Schur complement and Newton step of the surface block at a track.

    Parameters
    ----------
    chart, x : the surface ``chart.surface(x)`` the track was made with
    model : BodyModel
    q0 : ndarray of shape (nq,), the given first pose (its sites are the anchor)
    track : TrackResult of a run with that surface at ``weight``
    sites : sequence of str
    information : ndarray of shape (T, n, n), from :func:`image_information`
    weight : float, the constraint weight of the run
    anchor : float
        Weight of frame 0's rows relative to one frame's; ``inf``: frame 0's sites lie on
        the surface exactly (the Newton step keeps them there).
    damping : float, relative damping of the pose blocks (as the tracker's)
    usable : callable(diagnostics) -> bool, optional; frames for which it is False are
        left out (default: every frame)
    more : sequence of (track, information) pairs, optional
        Other runs with the same surface over the same frames, in frame order (the clip
        tracked backwards: :class:`geotrack.estimate.EstimateOptions` ``refine_runs``).
        The frame sums of all runs are averaged before the anchor is added, so the terms
        keep one run's scale: the runs see the same images.
    """
    runs = [(track, information), *more]
    sums = [_frame_sums(chart, x, model, r, sites, i, weight, damping, usable) for r, i in runs]
    g, S, chi2 = (sum(v[j] for v in sums) / len(sums) for j in range(3))
    rows = round(sum(v[3] for v in sums) / len(sums))
    used = min(v[4] for v in sums)
    k = chart.k
    w2 = weight**2
    p0 = model.site_positions(q0, sites)
    E0 = chart.jacobian(p0, x).reshape(-1, k)
    e0 = chart.residuals(p0, x).reshape(-1)
    if np.isinf(anchor):
        d0, Z = anchor_projection(E0, e0)
        if Z.shape[1]:
            dz = -_solve(Z.T @ S @ Z, Z.T @ (g + S @ d0))
            newton = d0 + Z @ dz
        else:
            newton = d0
    else:
        g = g + anchor * w2 * E0.T @ e0
        S = S + anchor * w2 * E0.T @ E0
        Z = np.eye(k)
        newton = -_solve(S, g)
    return JointTerms(g, S, newton, Z, chi2, rows - Z.shape[1], used)


# -- the outer iteration ------------------------------------------------------------------
@dataclass(frozen=True)
class JointEvaluation:
    """One tracking run of the joint iteration at ``chart.surface(x)``."""

    x: np.ndarray
    surface: object
    track: object
    terms: JointTerms
    step: float
    """``|newton|`` in metres (angles times the extent), the remaining Newton step."""
    accepted: bool


def newton_length(chart: Chart, step: np.ndarray, extent_m: float) -> float:
    """Largest component of a chart step in metres (direction coordinates × extent)."""
    return float(np.max(np.abs(np.where(chart.angular, extent_m, 1.0) * step), initial=0.0))


def secant_step(
    chart: Chart,
    previous: JointEvaluation,
    current: JointEvaluation,
    extent_m: float,
    most: float,
    min_cos: float = 0.7,
) -> np.ndarray:
    """The Newton step at ``current`` with its part along the last move lengthened by the
    secant: a step that covers only a fraction β of the way leaves a Newton step that
    shrinks by β per unit moved, so ``β = (d_prev − d_cur)·u / |Δx|`` along the unit
    direction ``u`` of the move ``Δx = x_cur − x_prev``, and the root of that line lies
    ``(d_cur·u) / β`` ahead. The factor ``1/β`` is clipped to ``[1, most]``, and it is 1
    (the plain step) unless the Newton step still points on along the move (cosine above
    ``min_cos``) and shrank along it (β > 0): a step is only ever lengthened, along a
    direction two runs agree on. Lengths in the chart's metres (:func:`newton_length`).

    This is the one-dimensional secant (Aitken's Δ² process, Anderson acceleration with
    one previous iterate, restricted to lengthening) on the fixed-point map "take the Newton
    step". It matters because the tracked poses are not the inner minimum the Schur
    complement assumes: each run's curvature is too stiff and its step too short, by a
    factor the runs themselves measure (door-full dev seeds: the Newton step shrank by
    1–15 % per run, and the hinge moved 2–3 mm per run when 50–70 mm off).
    """
    scale = np.where(chart.angular, extent_m, 1.0)
    dx = (current.x - previous.x) * scale
    d_prev = previous.terms.newton * scale
    d_cur = current.terms.newton * scale
    n = float(np.linalg.norm(dx))
    if n == 0.0:
        return current.terms.newton
    along = float(d_cur @ dx) / n
    if along <= min_cos * float(np.linalg.norm(d_cur)):
        return current.terms.newton
    beta = float((d_prev - d_cur) @ dx) / n**2
    factor = 1.0 if beta <= 0 else float(np.clip(1.0 / beta, 1.0, most))
    return current.terms.newton + (factor - 1.0) * along * (dx / n) / scale


def solve_joint(
    evaluate: Callable[[np.ndarray], tuple[object, JointTerms]],
    chart: Chart,
    merit: Callable[[object], float],
    *,
    extent_m: float,
    max_runs: int,
    tol_m: float,
    max_step_m: float,
    rtol: float = 0.0,
    tie: float = 0.0,
    expand: float = 4.0,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
    log: Callable[[str], None] | None = None,
    line_search: bool = False,
    secant_max: float = 1.0,
) -> tuple[list[JointEvaluation], str]:
    """Gauss–Newton on the surface block (module doc).

    ``evaluate(x)`` tracks with ``chart.surface(x)`` and returns ``(track, terms)``;
    ``merit(track)`` is the photometric criterion (lower is better); ``project(x)``, if
    given, maps a trial point back onto the surfaces through frame 0's sites (a hard
    anchor).

    ``line_search=False`` (default, as :class:`geotrack.estimate.EstimateOptions`): plain
    Gauss–Newton steps, each the Newton step shortened to at most ``max_step_m``; every
    run is accepted; stops when the Newton step is below ``tol_m`` or after ``max_runs``
    runs (``merit``, ``rtol``, ``tie`` and ``expand`` are not used). With ``secant_max``
    above 1, from the second step on the step's part along the direction just travelled is
    lengthened by the secant of the Newton steps (:func:`secant_step`), at most that many
    times.

    ``line_search=True``: the step lengths are chosen by the image. Each iteration follows
    the Newton direction ``d``: ``α = 1``, then ``expand``
    times further while the merit falls (at most ``max_step_m`` per trial), or ``α = ¼``
    when the first trial is worse; then one parabolic step through the best three points.
    A cycle is the Newton direction, then the 1-D Newton steps along the principal axes of
    the surface block (least determined first). Merits within the relative ``tie`` count as
    equal (the longest step among them is taken). Stops when the Newton step is below
    ``tol_m``, when a cycle improves the merit by no more than ``rtol`` (relative), or
    after ``max_runs`` runs. Returns every evaluation in order and the reason it stopped.
    """
    evals: list[JointEvaluation] = []

    def run(x, accepted=False):
        if project is not None:
            x = project(x)
        track, terms = evaluate(x)
        ev = JointEvaluation(
            x.copy(),
            chart.surface(x),
            track,
            terms,
            newton_length(chart, terms.newton, extent_m),
            accepted,
        )
        evals.append(ev)
        return ev

    def say(msg):
        if log is not None:
            log(msg)

    def search(current, f_cur, d):
        """Best (evaluation, merit) along ``current.x + α d``, α > 0 (None if no gain).

        Merits within the relative ``tie`` of each other are equal: the image cannot tell
        them apart, and the step the quadratic model asks for is taken."""
        length = newton_length(chart, d, extent_m)
        a_max = max_step_m / max(length, 1e-300)  # largest α per trial
        points = [(0.0, f_cur, current)]
        alpha = min(1.0, a_max)
        while len(evals) < max_runs:
            trial = run(current.x + alpha * d)
            f = merit(trial.track)
            points.append((alpha, f, trial))
            say(f"  line search: alpha {alpha:.3g} ({alpha * length * 1e3:.3g} mm), merit {f:.6g}")
            if f < min(p[1] for p in points[:-1]) * (1 - tie):  # clearly better: go further
                alpha = alpha + min(alpha * (expand - 1), a_max)
                continue
            if len(points) == 2 and f > f_cur * (1 + tie) and len(evals) < max_runs:
                alpha *= 0.25  # the first trial is clearly worse: one shorter step
                trial = run(current.x + alpha * d)
                points.append((alpha, merit(trial.track), trial))
                say(f"  line search: alpha {alpha:.3g}, merit {points[-1][1]:.6g}")
            break
        points.sort(key=lambda p: p[0])
        i = min(range(len(points)), key=lambda j: points[j][1])
        if 0 < i < len(points) - 1 and len(evals) < max_runs:
            (a0, f0, _), (a1, f1, _), (a2, f2, _) = points[i - 1 : i + 2]
            den = (a1 - a0) * (f1 - f2) - (a1 - a2) * (f1 - f0)
            if den > 0 and min(f0, f2) > f1 * (1 + tie):
                a_par = a1 - 0.5 * ((a1 - a0) ** 2 * (f1 - f2) - (a1 - a2) ** 2 * (f1 - f0)) / den
                if a0 < a_par < a2 and abs(a_par - a1) > 0.1 * (a2 - a0):
                    trial = run(current.x + a_par * d)
                    points.append((a_par, merit(trial.track), trial))
                    say(f"  line search: parabola alpha {a_par:.3g}, merit {points[-1][1]:.6g}")
        f_best = min(p[1] for p in points)
        tied = [p for p in points if p[1] <= f_best * (1 + tie)]
        _, f_chosen, best = max(tied, key=lambda p: p[0])  # the longest step among equals
        return (None, f_cur) if best is current else (best, f_chosen)

    def directions(terms):
        """The Newton step, then the 1-D Newton steps along the principal axes of the
        surface block (least determined first)."""
        out = [terms.newton]
        Z = terms.basis
        if Z.shape[1] > 1:
            vals, vecs = np.linalg.eigh(Z.T @ terms.schur @ Z)
            for j in np.argsort(vals):
                v = Z @ vecs[:, j]
                out.append(-(v @ terms.gradient) / max(vals[j], 1e-300) * v)
        return out

    current = run(np.zeros(chart.k), accepted=True)
    previous = None
    if not line_search:
        while True:
            if current.step < tol_m:
                return evals, f"converged: Newton step {current.step * 1e3:.3g} mm < tol"
            if len(evals) >= max_runs:
                return evals, f"max_rounds={max_runs} runs, Newton step {current.step * 1e3:.3g} mm"
            d = current.terms.newton
            if previous is not None and secant_max > 1.0:
                d = secant_step(chart, previous, current, extent_m, secant_max)
            length = newton_length(chart, d, extent_m)
            previous = current
            current = run(current.x + min(1.0, max_step_m / max(length, 1e-300)) * d, accepted=True)
            say(f"step to x = {np.round(current.x * 1e3, 3)}")
    f_cur = merit(current.track)
    while True:
        if current.step < tol_m:
            return evals, f"converged: Newton step {current.step * 1e3:.3g} mm < tol"
        if len(evals) >= max_runs:
            return evals, f"max_rounds={max_runs} runs, Newton step {current.step * 1e3:.3g} mm"
        f_start = f_cur
        for d in directions(current.terms):
            if len(evals) >= max_runs or newton_length(chart, d, extent_m) < 0.1 * tol_m:
                continue
            best, f_best = search(current, f_cur, d)
            if best is None:
                continue
            k = next(j for j, ev in enumerate(evals) if ev is best)
            evals[k] = JointEvaluation(
                best.x, best.surface, best.track, best.terms, best.step, True
            )
            current, f_cur = evals[k], f_best
            say(f"step to x = {np.round(current.x * 1e3, 3)}, merit {f_cur:.6g}")
        gain = (f_start - f_cur) / max(abs(f_start), 1e-300)
        if gain <= rtol and len(evals) < max_runs:
            return evals, f"the image criterion improved by {gain:.2%} <= rtol in a cycle"
