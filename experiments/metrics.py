"""Accuracy and cost metrics for tracked motion against simulation ground truth.

Pure functions on arrays: no I/O, no plotting, no Sequence objects. Every quantity carries
its unit in its name (``_deg``, ``_mm``, ``_px``, ``_mm_per_frame2``, ``_ms``, ...); inputs are SI
(metres, radians, seconds) as the tracker and the scenes produce them. All positions are
in the world frame unless a parameter says otherwise. ``T`` is the number of frames,
``J`` the number of joint centres (body frame origins of the body model).

Definitions (results/METRICS.md says which joints and sites each is applied to)
-------------------------------------------------------------------------------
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
    ``mean_j |p_est,j − p_true,j|`` per frame, mm, over the joint centres given.
    Root-relative (:func:`root_relative`): both skeletons translated so the root body's
    centre is at the origin first (removes global translation error, keeps orientation
    error). Procrustes-aligned (:func:`procrustes_mpjpe_mm`): the estimate is mapped by the
    least-squares similarity transform (rotation, isotropic scale, translation;
    :func:`umeyama`) onto the truth per frame before the mean — the error left in the pose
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
Acceleration error (:func:`acceleration_error_mm_per_frame2`)
    central second differences ``a_t = p_{t+1} − 2 p_t + p_{t−1}`` of every joint centre
    (per frame², no fps), then ``mean_j |a_est − a_true|``, mm/frame²; NaN in the first and
    last frame.
Jitter (:func:`jitter_mm_per_frame3`)
    third backward differences ``j_t = p_t − 3 p_{t−1} + 3 p_{t−2} − p_{t−3}`` of the
    ESTIMATED joint centres, then ``mean_j |j_t|``, mm/frame³; NaN in frames 0–2.
Site sliding (:func:`site_slide_mm_per_frame`)
    the part tangential to the constraint surfaces of the error in a site's per-frame
    displacement, ``|P_t((p_est,t − p_est,t−1) − (p_true,t − p_true,t−1))|``, mm/frame,
    ``P_t`` the projection onto the complement of the constraint normals at frame t.
Trajectory errors (:func:`umeyama`, :func:`absolute_trajectory_error_mm`,
:func:`relative_pose_error_mm`)
    evo's APE (translation part) after a Umeyama SE(3) or Sim(3) alignment of the whole
    estimated trajectory onto the truth, and RPE (translation part, consecutive pairs
    ``(t − δ, t)``): ``|R_est,t−δᵀ (p_est,t − p_est,t−δ) − R_true,t−δᵀ (p_true,t −
    p_true,t−δ)|``, which is the norm of the translation of evo's
    ``E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)``.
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
    "root_relative",
    "umeyama",
    "procrustes_mpjpe_mm",
    "site_error_components_mm",
    "constraint_violation_mm",
    "reprojection_error_px",
    "acceleration_error_mm_per_frame2",
    "jitter_mm_per_frame3",
    "site_slide_mm_per_frame",
    "absolute_trajectory_error_mm",
    "relative_pose_error_mm",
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
            new = {f"{name}_deg": np.degrees(np.abs(wrap_angle(a[:, adr] - b[:, adr])))}
        elif kind == "slide":
            new = {f"{name}_mm": _MM * np.abs(a[:, adr] - b[:, adr])}
        elif kind == "ball":
            new = {
                f"{name}_deg": np.degrees(
                    quaternion_angle(a[:, adr : adr + 4], b[:, adr : adr + 4])
                )
            }
        else:
            new = {
                f"{name}_rot_deg": np.degrees(
                    quaternion_angle(a[:, adr + 3 : adr + 7], b[:, adr + 3 : adr + 7])
                ),
                f"{name}_trans_mm": _MM
                * np.linalg.norm(a[:, adr : adr + 3] - b[:, adr : adr + 3], axis=1),
            }
        clash = sorted(set(new) & set(out))
        if clash:
            raise ValueError(
                f"joint {name!r} ({kind}) gives the error key(s) {clash} another joint already "
                "gave (e.g. a hinge 'x_rot' and a free joint 'x'); rename one of the joints"
            )
        out.update(new)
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


def root_relative(positions, root: int) -> np.ndarray:
    """Joint centres with joint centre ``root`` moved to the origin in every frame.

    Parameters
    ----------
    positions : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame.
    root : int
        Index of the root (pelvis) joint centre.

    Returns
    -------
    ndarray of shape (T, J, 3)
        ``p_j − p_root``, metres (the root row is 0).
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"positions must have shape (T, J, 3); got {p.shape}")
    if not 0 <= root < p.shape[1]:
        raise ValueError(f"root {root} is not a joint index of positions with J={p.shape[1]}")
    return p - p[:, root : root + 1]


def umeyama(src, dst, *, with_scale: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-squares similarity (or rigid) transform taking points ``src`` onto ``dst``.

    Minimises ``sum_i |dst_i − (s R src_i + t)|²`` (Umeyama 1991, eqs. 34–43, the same
    computation as evo's ``geometry.umeyama_alignment``): ``Σ = (1/n) Σ_i (dst_i − μ_d)
    (src_i − μ_s)ᵀ = U D Vᵀ``, ``R = U S Vᵀ`` with ``S = diag(1, 1, det(U)det(V))`` (no
    reflection), ``s = tr(D S) / σ²_src`` (1 without scale), ``t = μ_d − s R μ_s``.

    Parameters
    ----------
    src, dst : ndarray of shape (n, 3)
        Corresponding points (any unit, the same in both).
    with_scale : bool
        Estimate the scale (Sim(3)); otherwise ``s = 1`` (SE(3)).

    Returns
    -------
    rot : ndarray of shape (3, 3)
    trans : ndarray of shape (3,)
    scale : float

    Raises
    ------
    ValueError
        If fewer than two singular values of ``Σ`` exceed the rank tolerance of
        ``numpy.linalg.matrix_rank`` (σ_max · n · eps): the points are collinear or all
        equal and the rotation is not determined. (evo compares with eps alone, which on
        collinear points is decided by rounding: σ₂ came out 4e-16 on one machine, below
        eps on another.)
    """
    src, dst = _same_shape(src, dst, "src", "dst")
    if src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"src and dst must have shape (n, 3); got {src.shape}")
    rot, trans, scale, d = _umeyama(src, dst, with_scale)
    if np.count_nonzero(d > d[0] * max(src.shape) * np.finfo(float).eps) < 2:
        raise ValueError(
            "umeyama: degenerate point sets (collinear or all equal); the alignment is not "
            "determined — use a trajectory that moves in at least two directions"
        )
    return rot, trans, scale


def _umeyama(src, dst, with_scale: bool):
    """:func:`umeyama`'s transform and the singular values of ``Σ``, without the rank check.

    With fewer than two non-zero singular values the rotation is not unique, but every
    optimal one maps ``src`` to the same points: collinear ``src`` along ``a`` is mapped
    through ``R a = u₁`` alone (the first column of ``U``, whatever the others are), and with
    ``Σ = 0`` the scale is 0. So the aligned points, and the error left, are still the least
    squares optimum (Sim(3)); an all-equal ``src`` gives a NaN scale."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    u, d, vt = np.linalg.svd(xd.T @ xs / len(src))  # eq. 38
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:  # eq. 43
        sign[-1] = -1.0
    rot = u @ np.diag(sign) @ vt  # eq. 40
    var_s = np.mean(np.sum(xs**2, axis=1))  # eq. 36
    if not with_scale:
        scale = 1.0
    else:
        scale = float(np.sum(d * sign) / var_s) if var_s > 0 else np.nan  # eq. 42
    return rot, mu_d - scale * rot @ mu_s, scale, d  # eq. 41


def procrustes_mpjpe_mm(est, true) -> np.ndarray:
    """MPJPE after the per-frame similarity (Procrustes) alignment of ``est`` onto ``true``, mm.

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres. A frame whose joints are collinear (an arm held straight on
        its limit) is scored too: the rotation about the line is not determined, but the
        aligned points are (:func:`_umeyama`).

    Returns
    -------
    ndarray of shape (T,)
        NaN for frames with non-finite positions, or whose estimated joints all coincide.
    """
    est, true = _positions(est, true)
    ok = np.all(np.isfinite(est), axis=(1, 2)) & np.all(np.isfinite(true), axis=(1, 2))
    aligned = np.full_like(est, np.nan)
    for i in np.flatnonzero(ok):
        rot, trans, scale, _ = _umeyama(est[i], true[i], with_scale=True)
        aligned[i] = scale * est[i] @ rot.T + trans
    return mpjpe_mm(aligned, true)


def _normal_basis(normals: np.ndarray) -> np.ndarray:
    """Orthonormal columns (3, r) spanning the given normals (k, 3)."""
    basis, sv, _ = np.linalg.svd(normals.T, full_matrices=False)
    return basis[:, sv > 1e-9 * max(sv.max(), 1e-300)]


def _as_normals(normals, t: int) -> np.ndarray:
    n = np.asarray(normals, dtype=float)
    if n.ndim == 2:
        n = n[:, None, :]
    if n.ndim != 3 or n.shape[0] != t or n.shape[2] != 3:
        raise ValueError(f"normals must have shape (T, k, 3) with T={t}; got {n.shape}")
    return n


def _normal_part_mm(e_mm: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Norm of each row of ``e_mm`` (T, 3) projected onto the span of its normals (T, k, 3)."""
    return np.array([np.linalg.norm(_normal_basis(n).T @ e) for e, n in zip(e_mm, normals)])


def _split_mm(vectors_m: np.ndarray, normals) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Norms (T,) in mm of vectors (T, 3) in metres: total, the part in the span of the
    normals (T, k, 3) and the part orthogonal to it (``normal² + parallel² = total²``)."""
    e = _MM * vectors_m
    normal = _normal_part_mm(e, _as_normals(normals, len(e)))
    total = np.linalg.norm(e, axis=1)
    return total, normal, np.sqrt(np.maximum(total**2 - normal**2, 0.0))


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
    total, normal, parallel = _split_mm(est - true, normals)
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


def acceleration_error_mm_per_frame2(est, true) -> np.ndarray:
    """Mean per-joint error of the second-difference acceleration, mm/frame².

    Parameters
    ----------
    est, true : ndarray of shape (T, J, 3)
        Joint centres, metres (root-relative for the field's acceleration error).

    Returns
    -------
    ndarray of shape (T,)
        ``mean_j |(p_{t+1} − 2p_t + p_{t−1})_est − (…)_true|`` in mm per frame²; NaN at the
        first and last frame (no central difference there).
    """
    est, true = _positions(est, true)
    out = np.full(len(est), np.nan)
    if len(est) >= 3:
        acc = (est[2:] - 2 * est[1:-1] + est[:-2]) - (true[2:] - 2 * true[1:-1] + true[:-2])
        out[1:-1] = _MM * np.linalg.norm(acc, axis=2).mean(axis=1)
    return out


def jitter_mm_per_frame3(est) -> np.ndarray:
    """Mean per-joint norm of the third difference (jerk) of estimated joint centres.

    Parameters
    ----------
    est : ndarray of shape (T, J, 3)
        Joint centres, metres.

    Returns
    -------
    ndarray of shape (T,)
        ``mean_j |p_t − 3p_{t−1} + 3p_{t−2} − p_{t−3}|`` in mm per frame³; NaN in frames 0–2.
    """
    p = np.asarray(est, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"est must have shape (T, J, 3); got {p.shape}")
    out = np.full(len(p), np.nan)
    if len(p) >= 4:
        jerk = p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3]
        out[3:] = _MM * np.linalg.norm(jerk, axis=2).mean(axis=1)
    return out


def site_slide_mm_per_frame(est, true, normals) -> np.ndarray:
    """Sliding of a constrained site along its surface relative to the true motion, mm/frame.

    Parameters
    ----------
    est, true : ndarray of shape (T, 3)
        Estimated and true site positions, metres, world frame.
    normals : ndarray of shape (T, k, 3) or (T, 3)
        Normals of the site's constraint surfaces at the TRUE site position.

    Returns
    -------
    ndarray of shape (T,)
        ``|P_t((p_est,t − p_est,t−1) − (p_true,t − p_true,t−1))|``, ``P_t`` the projection
        onto the complement of the normals of frame t; NaN at frame 0. For a site at rest in
        the truth (a planted foot) it is the tangential speed of the estimated site.
    """
    est, true = _same_shape(est, true, "est", "true")
    if est.ndim != 2 or est.shape[1] != 3:
        raise ValueError(f"site positions must have shape (T, 3); got {est.shape}")
    n = _as_normals(normals, len(est))
    out = np.full(len(est), np.nan)
    if len(est) >= 2:
        out[1:] = _split_mm(np.diff(est, axis=0) - np.diff(true, axis=0), n[1:])[2]
    return out


def absolute_trajectory_error_mm(est, true, *, with_scale: bool) -> np.ndarray:
    """evo's APE (translation part) of a point trajectory after Umeyama alignment, mm.

    The whole estimated trajectory is mapped by the least-squares SE(3) (``with_scale``
    False) or Sim(3) transform onto the true one (:func:`umeyama`, over the frames where both
    are finite), then ``|p_true,t − (s R p_est,t + t)|`` per frame. ATE is the RMSE of it.

    Parameters
    ----------
    est, true : ndarray of shape (T, 3)
        Estimated and true positions, metres, world frame.
    with_scale : bool

    Returns
    -------
    ndarray of shape (T,)
        NaN where a position is not finite, and everywhere when the true and estimated
        points do not determine the alignment (:func:`umeyama` raises for them).
    """
    est, true = _same_shape(est, true, "est", "true")
    if est.ndim != 2 or est.shape[1] != 3:
        raise ValueError(f"positions must have shape (T, 3); got {est.shape}")
    ok = np.all(np.isfinite(est), axis=1) & np.all(np.isfinite(true), axis=1)
    out = np.full(len(est), np.nan)
    if ok.sum() < 3:
        return out
    try:
        rot, trans, scale = umeyama(est[ok], true[ok], with_scale=with_scale)
    except ValueError:
        return out
    out[ok] = _MM * np.linalg.norm(true[ok] - (scale * est[ok] @ rot.T + trans), axis=1)
    return out


def relative_pose_error_mm(est_pos, est_rot, true_pos, true_rot, *, delta: int = 1) -> np.ndarray:
    """evo's RPE (translation part) over consecutive pose pairs ``(t − delta, t)``, mm.

    With poses ``P`` (estimate) and ``Q`` (truth), evo's error pose is
    ``E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)`` and the error ``|trans(E)|``, which equals
    ``|R_P,iᵀ (p_j − p_i) − R_Q,iᵀ (q_j − q_i)|``: the difference of the two relative
    motions, each in its own frame at ``i``. No alignment (RPE is invariant to a rigid one).

    Parameters
    ----------
    est_pos, true_pos : ndarray of shape (T, 3)
        Positions, metres, world frame.
    est_rot, true_rot : ndarray of shape (T, 3, 3)
        Orientations, frame-to-world rotation matrices.
    delta : int
        Pair distance in frames (≥ 1).

    Returns
    -------
    ndarray of shape (T,)
        The error of pair ``(t − delta, t)`` at frame t; NaN in the first ``delta`` frames
        and where a pose is not finite.
    """
    p, q = _same_shape(est_pos, true_pos, "est_pos", "true_pos")
    rp, rq = _same_shape(est_rot, true_rot, "est_rot", "true_rot")
    if p.ndim != 2 or p.shape[1] != 3 or rp.shape != (len(p), 3, 3):
        raise ValueError(
            f"positions must have shape (T, 3) and rotations (T, 3, 3); got {p.shape}, {rp.shape}"
        )
    if not (isinstance(delta, (int, np.integer)) and delta >= 1):
        raise ValueError(f"delta must be a positive number of frames; got {delta!r}")
    out = np.full(len(p), np.nan)
    if len(p) > delta:
        rel_p = np.einsum("tji,tj->ti", rp[:-delta], p[delta:] - p[:-delta])
        rel_q = np.einsum("tji,tj->ti", rq[:-delta], q[delta:] - q[:-delta])
        out[delta:] = _MM * np.linalg.norm(rel_p - rel_q, axis=1)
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
