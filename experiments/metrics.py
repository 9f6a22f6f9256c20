"""Accuracy and cost metrics for tracked motion against simulation ground truth.

Pure functions on arrays: no I/O, no plotting, no Sequence objects. Every quantity carries
its unit in its name (``_deg``, ``_mm``, ``_px``, ``_mm_s2``, ``_ms``); inputs are SI
(metres, radians, seconds) as the tracker and the scenes produce them. All positions are
in the world frame unless a parameter says otherwise. ``T`` is the number of frames,
``J`` the number of joint centres (body frame origins of the body model).

Definitions (the same text is in results/METRICS.md)
-----------------------------------------------------
Joint-angle error, per tracked joint and frame (:func:`joint_errors`)
    hinge: ``|wrap(q_est − q_true)|`` in degrees, ``wrap`` to [−180°, 180°) so a full
    turn is no error; slide: ``|q_est − q_true|`` in mm; ball and the free root's
    orientation: the rotation angle of ``q_trueᶜ ⊗ q_est``, ``2 acos(|⟨q_est, q_true⟩|)``
    in degrees (sign-invariant, unit-normalised); the free root's translation: Euclidean
    distance in mm, reported separately from the angles.
Joint-angle RMSE (:func:`joint_rmse_deg`)
    per joint: ``sqrt(mean_t e_t²)``; overall: ``sqrt(mean_{t,j} e_tj²)`` over every
    angular tracked joint (hinges, balls, the root orientation) and every frame.
MPJPE (:func:`mpjpe_mm`)
    ``mean_j |p_est,j − p_true,j|`` per frame, mm, over the joint centres. Pelvis-aligned
    (:func:`pelvis_aligned_mpjpe_mm`): both skeletons translated so the root body's centre
    is at the origin before the mean (removes global translation error, keeps orientation
    error). Procrustes-aligned (:func:`procrustes_mpjpe_mm`): the estimate is mapped by
    the least-squares similarity transform (rotation, isotropic scale, translation;
    Umeyama 1991) onto the truth per frame before the mean — the error left in the pose
    shape only.
Constrained-site error (:func:`site_error_components_mm`)
    ``e = p_est − p_true`` of a constrained site, mm, split by the unit normals ``n_i`` of
    the constraint surfaces at the TRUE site position: the normal component is the norm of
    the projection of ``e`` onto ``span{n_i}`` (the directions the constraints fix), the
    parallel component the norm of the rest (drift parallel to the plane for one plane;
    along the arc for the door's cylinder ∩ plane).
Constraint violation (:func:`constraint_violation_mm`)
    unsigned distance of the ESTIMATED site to the TRUE locus (``locus.distance``), mm.
Reprojection error (:func:`reprojection_error_px`)
    ``mean_j |π(p_est,j) − π(p_true,j)|`` per frame in pixels, ``π = Camera.project``.
Acceleration error (:func:`acceleration_error_mm_s2`)
    central second differences ``a_t = (p_{t+1} − 2 p_t + p_{t−1}) fps²`` of every joint
    centre, then ``mean_j |a_est − a_true|``, mm/s²; NaN in the first and last frame.
Drift (:func:`first_lost_frame`)
    the error-vs-frame curve itself, and the first frame whose error exceeds a lost-track
    threshold (−1 if never).
Time per frame (:func:`time_per_frame_ms`)
    wall-clock seconds per tracked frame × 1000.
Estimated surfaces (:func:`surface_errors`)
    plane: angle between normals ``acos(|n_est · n_true|)`` in degrees and the offset
    difference after orienting both normals alike, mm; sphere: centre distance and radius
    difference, mm; cylinder: axis angle (sign-invariant), distance of the true axis point
    from the estimated axis line, radius difference, mm; a curve compares its two
    surfaces pairwise (the ``a`` and ``b`` of the same type).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from geotrack.surfaces import Curve, Cylinder, Plane, Sphere

__all__ = [
    "JOINT_KINDS",
    "wrap_angle",
    "quaternion_angle",
    "joint_errors",
    "joint_rmse_deg",
    "mpjpe_mm",
    "pelvis_aligned_mpjpe_mm",
    "procrustes_mpjpe_mm",
    "site_error_components_mm",
    "constraint_violation_mm",
    "reprojection_error_px",
    "acceleration_error_mm_s2",
    "first_lost_frame",
    "time_per_frame_ms",
    "surface_errors",
]

#: Joint kinds understood by :func:`joint_errors`, with their qpos widths.
JOINT_KINDS = {"free": 7, "ball": 4, "slide": 1, "hinge": 1}

_MM = 1000.0


def _same_shape(a, b, name_a: str, name_b: str) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(
            f"{name_a} and {name_b} must have the same shape; got {a.shape}, {b.shape}"
        )
    return a, b


def _positions(est, true) -> tuple[np.ndarray, np.ndarray]:
    est, true = _same_shape(est, true, "est", "true")
    if est.ndim != 3 or est.shape[2] != 3:
        raise ValueError(f"positions must have shape (T, J, 3); got {est.shape}")
    return est, true


def wrap_angle(rad) -> np.ndarray:
    """Angles in radians wrapped to [−π, π)."""
    return (np.asarray(rad, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def quaternion_angle(q_est, q_true) -> np.ndarray:
    """Rotation angle between unit quaternions, radians, in [0, π].

    Parameters
    ----------
    q_est, q_true : ndarray of shape (..., 4)
        Quaternions (any component order, the same in both; normalised here).

    Returns
    -------
    ndarray of shape (...)
        ``2 acos(|⟨q_est, q_true⟩|)``; ``q`` and ``−q`` are the same rotation.
    """
    a, b = _same_shape(q_est, q_true, "q_est", "q_true")
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    dot = np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)
    return 2.0 * np.arccos(dot)


def joint_errors(q_est, q_true, joints: Sequence[tuple[str, str, int]]) -> dict[str, np.ndarray]:
    """Per-frame error of every listed joint.

    Parameters
    ----------
    q_est, q_true : ndarray of shape (T, nq)
        Estimated and true generalised positions (MuJoCo qpos layout: a free joint is
        ``x y z qw qx qy qz`` in metres and a unit quaternion).
    joints : sequence of (name, kind, qposadr)
        The joints to score; ``kind`` in :data:`JOINT_KINDS`, ``qposadr`` the joint's first
        qpos index (``model.jnt_qposadr``).

    Returns
    -------
    dict of str to ndarray of shape (T,)
        ``"<name>_deg"`` for hinge and ball joints; ``"<name>_mm"`` for slide joints; a free
        joint gives ``"<name>_rot_deg"`` and ``"<name>_trans_mm"``.
    """
    a, b = _same_shape(q_est, q_true, "q_est", "q_true")
    if a.ndim != 2:
        raise ValueError(f"q_est must have shape (T, nq); got {a.shape}")
    out: dict[str, np.ndarray] = {}
    for name, kind, adr in joints:
        if kind not in JOINT_KINDS:
            raise ValueError(
                f"joint {name!r} has kind {kind!r}; expected one of {sorted(JOINT_KINDS)}"
            )
        if not 0 <= adr <= a.shape[1] - JOINT_KINDS[kind]:
            raise ValueError(f"joint {name!r} qposadr {adr} is outside qpos of width {a.shape[1]}")
        if kind == "hinge":
            out[f"{name}_deg"] = np.degrees(np.abs(wrap_angle(a[:, adr] - b[:, adr])))
        elif kind == "slide":
            out[f"{name}_mm"] = _MM * np.abs(a[:, adr] - b[:, adr])
        elif kind == "ball":
            out[f"{name}_deg"] = np.degrees(
                quaternion_angle(a[:, adr : adr + 4], b[:, adr : adr + 4])
            )
        else:
            out[f"{name}_rot_deg"] = np.degrees(
                quaternion_angle(a[:, adr + 3 : adr + 7], b[:, adr + 3 : adr + 7])
            )
            out[f"{name}_trans_mm"] = _MM * np.linalg.norm(
                a[:, adr : adr + 3] - b[:, adr : adr + 3], axis=1
            )
    return out


def joint_rmse_deg(errors: dict[str, np.ndarray]) -> tuple[dict[str, float], float]:
    """RMSE over frames of every angular error series, and the overall RMSE.

    Parameters
    ----------
    errors : dict of str to ndarray of shape (T,)
        The output of :func:`joint_errors`; only the ``*_deg`` entries are used.

    Returns
    -------
    per_joint : dict of str to float
        ``"<key>" → sqrt(mean_t e²)`` in degrees, keys as in ``errors`` (``*_deg``).
    overall : float
        ``sqrt(mean over frames and angular joints of e²)``, degrees (NaN if none).
    """
    angular = {k: np.asarray(v, dtype=float) for k, v in errors.items() if k.endswith("_deg")}
    per_joint = {k: float(np.sqrt(np.mean(v**2))) for k, v in angular.items()}
    if not angular:
        return per_joint, float("nan")
    stacked = np.stack(list(angular.values()))
    return per_joint, float(np.sqrt(np.mean(stacked**2)))


def mpjpe_mm(est, true) -> np.ndarray:
    """Mean per-joint position error per frame, mm.

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame.

    Returns
    -------
    ndarray of shape (T,)
    """
    est, true = _positions(est, true)
    return _MM * np.linalg.norm(est - true, axis=2).mean(axis=1)


def pelvis_aligned_mpjpe_mm(est, true, root: int = 0) -> np.ndarray:
    """MPJPE after translating both skeletons so joint centre ``root`` is at the origin, mm.

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame.
    root : int
        Index of the root (pelvis) joint centre.

    Returns
    -------
    ndarray of shape (T,)
    """
    est, true = _positions(est, true)
    return mpjpe_mm(est - est[:, root : root + 1], true - true[:, root : root + 1])


def _umeyama(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``src`` (J, 3) mapped by the least-squares similarity transform onto ``dst``."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    u, s, vt = np.linalg.svd(xd.T @ xs / len(src))
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[-1] = -1.0
    rot = u @ np.diag(d) @ vt
    var_s = np.mean(np.sum(xs**2, axis=1))
    scale = float(np.sum(s * d) / var_s) if var_s > 0 else 1.0
    return scale * xs @ rot.T + mu_d


def procrustes_mpjpe_mm(est, true) -> np.ndarray:
    """MPJPE after the per-frame similarity (Procrustes) alignment of ``est`` onto ``true``, mm.

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres; J ≥ 3 not all collinear.

    Returns
    -------
    ndarray of shape (T,)
        NaN for frames with non-finite positions.
    """
    est, true = _positions(est, true)
    ok = np.all(np.isfinite(est), axis=(1, 2)) & np.all(np.isfinite(true), axis=(1, 2))
    aligned = np.full_like(est, np.nan)
    for i in np.flatnonzero(ok):
        aligned[i] = _umeyama(est[i], true[i])
    return mpjpe_mm(aligned, true)


def site_error_components_mm(est, true, normals) -> dict[str, np.ndarray]:
    """A constrained site's error split into the constrained and the free directions, mm.

    Parameters
    ----------
    est, true : ndarray of shape (T, 3)
        Estimated and true site positions, metres, world frame.
    normals : ndarray of shape (T, k, 3) or (T, 3)
        Normals of the k constraint surfaces at the true site position (need not be unit or
        orthogonal; they span the constrained directions).

    Returns
    -------
    dict with ``"total_mm"``, ``"normal_mm"``, ``"parallel_mm"``, each (T,)
        ``normal² + parallel² = total²``.
    """
    est, true = _same_shape(est, true, "est", "true")
    if est.ndim != 2 or est.shape[1] != 3:
        raise ValueError(f"site positions must have shape (T, 3); got {est.shape}")
    n = np.asarray(normals, dtype=float)
    if n.ndim == 2:
        n = n[:, None, :]
    if n.ndim != 3 or n.shape[0] != len(est) or n.shape[2] != 3:
        raise ValueError(f"normals must have shape (T, k, 3) with T={len(est)}; got {n.shape}")
    e = _MM * (est - true)
    normal = np.empty(len(e))
    for i, (ei, ni) in enumerate(zip(e, n, strict=True)):
        basis, sv, _ = np.linalg.svd(ni.T, full_matrices=False)  # columns span the normals
        basis = basis[:, sv > 1e-9 * max(sv.max(), 1e-300)]
        normal[i] = np.linalg.norm(basis.T @ ei)
    total = np.linalg.norm(e, axis=1)
    parallel = np.sqrt(np.maximum(total**2 - normal**2, 0.0))
    return {"total_mm": total, "normal_mm": normal, "parallel_mm": parallel}


def constraint_violation_mm(site_est, locus) -> np.ndarray:
    """Distance of the estimated site to the TRUE constraint locus, mm.

    Parameters
    ----------
    site_est : ndarray of shape (T, 3)
        Estimated site positions, metres, world frame.
    locus : geotrack locus (Plane, Cylinder, Curve, ...)
        The true surface/curve; anything with ``distance(points (N, 3)) -> (N,)`` metres.

    Returns
    -------
    ndarray of shape (T,)
    """
    p = np.asarray(site_est, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"site_est must have shape (T, 3); got {p.shape}")
    return _MM * np.asarray(locus.distance(p), dtype=float)


def reprojection_error_px(est, true, camera) -> np.ndarray:
    """Mean 2D distance between the projected estimated and true joint centres, pixels.

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame (in front of the camera).
    camera : geotrack.Camera

    Returns
    -------
    ndarray of shape (T,)
    """
    est, true = _positions(est, true)
    t, j = est.shape[:2]
    uv_e = camera.project(est.reshape(-1, 3)).reshape(t, j, 2)
    uv_t = camera.project(true.reshape(-1, 3)).reshape(t, j, 2)
    return np.linalg.norm(uv_e - uv_t, axis=2).mean(axis=1)


def acceleration_error_mm_s2(est, true, fps: float) -> np.ndarray:
    """Mean per-joint error of the second-difference acceleration, mm/s².

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame, sampled at ``fps``.
    fps : float
        Frames per second (> 0).

    Returns
    -------
    ndarray of shape (T,)
        NaN at the first and last frame (no central difference there).
    """
    est, true = _positions(est, true)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number; got {fps!r}")
    out = np.full(len(est), np.nan)
    if len(est) >= 3:
        acc = (est[2:] - 2 * est[1:-1] + est[:-2]) - (true[2:] - 2 * true[1:-1] + true[:-2])
        out[1:-1] = _MM * fps**2 * np.linalg.norm(acc, axis=2).mean(axis=1)
    return out


def first_lost_frame(error, threshold: float) -> int:
    """The first frame whose error exceeds ``threshold`` (same unit), or −1 if none.

    Parameters
    ----------
    error : ndarray of shape (T,)
        An error-vs-frame curve (NaN never counts as lost).
    threshold : float
    """
    e = np.asarray(error, dtype=float)
    if e.ndim != 1:
        raise ValueError(f"error must have shape (T,); got {e.shape}")
    above = np.flatnonzero(np.nan_to_num(e, nan=-np.inf) > threshold)
    return int(above[0]) if above.size else -1


def time_per_frame_ms(seconds) -> np.ndarray:
    """Per-frame wall-clock seconds (T,) → milliseconds (T,)."""
    return 1000.0 * np.asarray(seconds, dtype=float)


def _plane_errors(est: Plane, true: Plane) -> dict[str, float]:
    sign = 1.0 if float(est.normal @ true.normal) >= 0 else -1.0
    cos = np.clip(abs(float(est.normal @ true.normal)), 0.0, 1.0)
    return {
        "normal_angle_deg": float(np.degrees(np.arccos(cos))),
        "offset_mm": _MM * abs(sign * est.offset - true.offset),
    }


def _cylinder_errors(est: Cylinder, true: Cylinder) -> dict[str, float]:
    cos = np.clip(abs(float(est.axis @ true.axis)), 0.0, 1.0)
    v = true.point - est.point
    return {
        "axis_angle_deg": float(np.degrees(np.arccos(cos))),
        "axis_offset_mm": _MM * float(np.linalg.norm(v - (v @ est.axis) * est.axis)),
        "radius_mm": _MM * abs(est.radius - true.radius),
    }


def _sphere_errors(est: Sphere, true: Sphere) -> dict[str, float]:
    return {
        "center_mm": _MM * float(np.linalg.norm(est.center - true.center)),
        "radius_mm": _MM * abs(est.radius - true.radius),
    }


_SURFACE_ERRORS = {Plane: _plane_errors, Cylinder: _cylinder_errors, Sphere: _sphere_errors}


def surface_errors(est, true) -> dict[str, float]:
    """Geometric error of an estimated constraint surface against the true one.

    Parameters
    ----------
    est, true : Plane, Sphere, Cylinder or Curve of the same type
        A Curve is compared surface by surface, matched by type (cylinder with cylinder);
        the keys get the prefix ``a_`` or ``b_`` of the TRUE curve's surface.

    Returns
    -------
    dict of str to float
        Angles in degrees (``*_deg``), lengths in mm (``*_mm``), see the module docstring.
    """
    if isinstance(est, Curve) and isinstance(true, Curve):
        pairs = [(est.a, true.a), (est.b, true.b)]
        if type(est.a) is not type(true.a):
            pairs = [(est.b, true.a), (est.a, true.b)]
        out: dict[str, float] = {}
        for (e, t), prefix in zip(pairs, ("a_", "b_"), strict=True):
            out.update({prefix + k: v for k, v in surface_errors(e, t).items()})
        return out
    fn = _SURFACE_ERRORS.get(type(true))
    if fn is None or type(est) is not type(true):
        raise ValueError(
            f"surface_errors compares two Planes, Spheres, Cylinders or Curves of the same "
            f"type; got {type(est).__name__} and {type(true).__name__}"
        )
    return fn(est, true)
