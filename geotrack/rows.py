"""Linear rows of eq. (9): one gradient row per model pixel (eqs. 2–4) and the rows of the
geometric constraints (eq. 8, sec. 2.3).

A model point p on body b, world frame, is at ``x = R p + t`` in the camera frame. Its
image velocity obeys ``Gᵀ ẋ = −E_t`` (eq. 2) with

    G = ( f_x E_X / z,  f_y E_Y / z,  −(X E_X + Y E_Y) / z ),   X = u − c_x,  Y = v − c_y,

(the paper's f and X = f x / z, Y = f y / z measured from the principal point), and
``ẋ = R ṗ = R J q̇`` (eq. 3), so each pixel gives the row ``Gᵀ R J`` (eq. 4).
"""

from __future__ import annotations

import numpy as np

from geotrack.body_model import BodyModel
from geotrack.camera import Camera

__all__ = [
    "gradient_vectors",
    "pixel_rows",
    "pixel_normal_equations",
    "constraint_rows",
    "body_segments",
]


def gradient_vectors(camera: Camera, points_cam, ex, ey) -> np.ndarray:
    """G of eq. (2) for camera-frame points (N, 3), metres, and image gradients
    ``ex``, ``ey`` (N,), brightness per pixel. Returns (N, 3), brightness per metre."""
    p = np.asarray(points_cam, dtype=float)
    z = p[:, 2]
    X = camera.fx * p[:, 0] / z  # = u − c_x
    Y = camera.fy * p[:, 1] / z  # = v − c_y
    return np.stack([camera.fx * ex / z, camera.fy * ey / z, -(X * ex + Y * ey) / z], 1)


def pixel_rows(G, R, bodies, points_world, xpos, jacp, jacr, segments=None) -> np.ndarray:
    """Rows ``Gᵀ R J`` of eq. (4), shape (N, n_dofs).

    Parameters
    ----------
    G : ndarray of shape (N, 3), from :func:`gradient_vectors`
    R : ndarray of shape (3, 3), world-to-camera rotation
    bodies : ndarray of shape (N,), int, body id of each point
    points_world : ndarray of shape (N, 3), metres, world frame
    xpos, jacp, jacr : per-body origins (nbody, 3) and Jacobians (nbody, 3, n_dofs) from
        :meth:`BodyModel.body_jacobians`
    segments : list of (body, start, stop), optional
        The runs of ``bodies`` when it is sorted (``ModelPoints.segments``), to skip
        finding them again.

    Notes
    -----
    With ``J = jacp_b − skew(p − xpos_b) jacr_b`` and ``g = Rᵀ G`` (world frame),
    ``gᵀ J = gᵀ jacp_b − (g × (p − xpos_b))ᵀ jacr_b``; evaluated per body, so the cost is
    a few matrix products instead of an (N, 3, n_dofs) array. Points sorted by body (as the
    tracker keeps them) are processed in contiguous runs.
    """
    g = np.asarray(G, dtype=float) @ R
    bodies = np.asarray(bodies)
    p = np.asarray(points_world)
    rows = np.empty((len(g), jacp.shape[2]))
    order = None if segments is not None or _is_sorted(bodies) else np.argsort(bodies)
    if order is not None:
        g, p, bodies = g[order], p[order], bodies[order]
    d = p - xpos[bodies]
    gxr = np.empty_like(g)  # g × (p − xpos_b), written out (np.cross is slow per call)
    gxr[:, 0] = g[:, 1] * d[:, 2] - g[:, 2] * d[:, 1]
    gxr[:, 1] = g[:, 2] * d[:, 0] - g[:, 0] * d[:, 2]
    gxr[:, 2] = g[:, 0] * d[:, 1] - g[:, 1] * d[:, 0]
    for b, lo, hi in body_segments(bodies) if segments is None else segments:
        rows[lo:hi] = g[lo:hi] @ jacp[b] - gxr[lo:hi] @ jacr[b]
    if order is not None:
        rows[order] = rows.copy()
    return rows


def pixel_normal_equations(
    G, R, bodies, points_world, xpos, jacp, jacr, r, rho, segments=None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Normal equations ``(AᵀρA, Aᵀρr)`` of the rows ``A`` of :func:`pixel_rows` and
    ``s² = ‖diag(√ρ) A‖_F²``, without forming A.

    Arguments as for :func:`pixel_rows`, with ``r``, ``rho`` (N,) the right-hand sides and
    the weights of the rows.

    Notes
    -----
    Each row is ``hᵀ K_b`` with ``h = (g, (p − xpos_b) × g)`` (6,) and
    ``K_b = [jacp_b; jacr_b]`` (6, n_dofs) (see :func:`pixel_rows`), so
    ``AᵀρA = Σ_b K_bᵀ S_b K_b`` with ``S_b = Σ ρ h hᵀ`` over the body's points (6, 6) and
    ``Aᵀρr = Σ_b K_bᵀ Σ ρ r h``: per body two products of 6 columns instead of the
    n_dofs² work per point of ``AᵀρA``; ``s² = tr(AᵀρA)``. Equal to the sums over A up to
    rounding (about 1e-16 relative).
    """
    g = np.asarray(G, dtype=float) @ R
    bodies = np.asarray(bodies)
    p = np.asarray(points_world)
    r, rho = np.asarray(r, dtype=float), np.asarray(rho, dtype=float)
    n = jacp.shape[2]
    if segments is None:
        order = np.argsort(bodies, kind="stable")
        g, p, bodies, r, rho = g[order], p[order], bodies[order], r[order], rho[order]
        segments = body_segments(bodies)
    d = p - xpos[bodies]
    h = np.empty((len(g), 7))  # (h, r)
    h[:, :3] = g
    h[:, 3] = d[:, 1] * g[:, 2] - d[:, 2] * g[:, 1]  # (p − xpos_b) × g, written out
    h[:, 4] = d[:, 2] * g[:, 0] - d[:, 0] * g[:, 2]
    h[:, 5] = d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0]
    h[:, 6] = r
    hw = h[:, :6] * rho[:, None]
    S = np.empty((len(segments), 6, 7))  # per body (S_b | Σ ρ r h)
    for k, (_, lo, hi) in enumerate(segments):
        S[k] = hw[lo:hi].T @ h[lo:hi]
    K = np.concatenate([jacp, jacr], axis=1)[[b for b, _, _ in segments]]  # (k, 6, n)
    Ks = K.reshape(-1, n)
    M = Ks.T @ (S[:, :, :6] @ K).reshape(-1, n)
    M = 0.5 * (M + M.T)
    return M, Ks.T @ S[:, :, 6].reshape(-1), float(np.trace(M))


def _is_sorted(a: np.ndarray) -> bool:
    return len(a) < 2 or bool(np.all(a[1:] >= a[:-1]))


def body_segments(bodies: np.ndarray) -> list[tuple[int, int, int]]:
    """``(body, start, stop)`` of each run of equal ids in sorted ``bodies`` (N,)."""
    if len(bodies) == 0:
        return []
    starts = np.flatnonzero(np.r_[True, bodies[1:] != bodies[:-1]])
    stops = np.r_[starts[1:], len(bodies)]
    return [(int(bodies[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def constraint_rows(
    body: BodyModel, qpos, constraints
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unweighted rows ``nᵀ J q̇ = d − nᵀ p`` of each site constraint (eq. 8, sec. 2.3).

    Curved surfaces give their tangent-plane row at the nearest surface point, curves two
    rows, fixed points three.

    Returns
    -------
    C : ndarray of shape (m, n_dofs), metres per unit of q̇
    c : ndarray of shape (m,), metres
    weights : ndarray of shape (m,), the constraint weight ``w_i`` of each row
    """
    if not constraints:
        return np.zeros((0, body.n_dofs)), np.zeros(0), np.zeros(0)
    p, jac = body.site_jacobians(qpos, [c.site for c in constraints])
    rows: list = [None] * len(constraints)
    groups: dict[int, list[int]] = {}  # one linear_rows call per locus object
    for i, con in enumerate(constraints):
        groups.setdefault(id(con.surface), []).append(i)
    for members in groups.values():
        A, b = constraints[members[0]].surface.linear_rows(p[members])
        for k, i in enumerate(members):
            rows[i] = (A[k] @ jac[i], b[k], np.full(len(b[k]), constraints[i].weight))
    C, c, w = zip(*rows, strict=True)
    return np.concatenate(C), np.concatenate(c), np.concatenate(w)
