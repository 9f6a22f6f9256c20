"""Every metric on a toy case whose value is known exactly by hand."""

import numpy as np
import pytest

from experiments import metrics as m
from geotrack import Camera, Curve, Cylinder, Plane, Sphere


def _quat_z(angle_rad: float) -> np.ndarray:
    """(w, x, y, z) quaternion of a rotation about z."""
    return np.array([np.cos(angle_rad / 2), 0.0, 0.0, np.sin(angle_rad / 2)])


def test_wrap_angle_maps_full_turns_to_zero_and_keeps_sign():
    np.testing.assert_allclose(
        m.wrap_angle([0.0, 2 * np.pi, 0.5, -0.5, 3 * np.pi / 2]),
        [0.0, 0.0, 0.5, -0.5, -np.pi / 2],
        atol=1e-12,
    )


def test_quaternion_angle_is_sign_invariant_and_exact():
    a = _quat_z(0.0)
    b = _quat_z(np.radians(30.0))
    assert m.quaternion_angle(a, b) == pytest.approx(np.radians(30.0), abs=1e-12)
    assert m.quaternion_angle(a, -b) == pytest.approx(np.radians(30.0), abs=1e-12)
    # unnormalised input is normalised
    assert m.quaternion_angle(2 * a, 3 * b) == pytest.approx(np.radians(30.0), abs=1e-12)


def test_joint_errors_free_hinge_slide_ball():
    # qpos layout: root free (0..6), knee hinge (7), slider (8), ball (9..12)
    q_true = np.zeros((2, 13))
    q_true[:, 3] = 1.0
    q_true[:, 9] = 1.0
    q_est = q_true.copy()
    q_est[1, 0:3] = [0.003, 0.004, 0.0]  # 5 mm root translation
    q_est[1, 3:7] = _quat_z(np.radians(10.0))  # 10 deg root rotation
    q_est[0, 7] = np.radians(-20.0)
    q_est[1, 7] = np.radians(350.0)  # = -10 deg after wrapping
    q_est[1, 8] = 0.002
    q_est[0, 9:13] = _quat_z(np.radians(90.0))
    joints = [
        ("root", "free", 0),
        ("knee", "hinge", 7),
        ("slider", "slide", 8),
        ("neck", "ball", 9),
    ]
    err = m.joint_errors(q_est, q_true, joints)
    assert set(err) == {"root_rot_deg", "root_trans_mm", "knee_deg", "slider_mm", "neck_deg"}
    np.testing.assert_allclose(err["root_trans_mm"], [0.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(err["root_rot_deg"], [0.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(err["knee_deg"], [20.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(err["slider_mm"], [0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(err["neck_deg"], [90.0, 0.0], atol=1e-9)


def test_joint_errors_rejects_unknown_kind_and_bad_address():
    q = np.zeros((1, 3))
    with pytest.raises(ValueError, match="expected one of"):
        m.joint_errors(q, q, [("j", "screw", 0)])
    with pytest.raises(ValueError, match="outside qpos"):
        m.joint_errors(q, q, [("j", "ball", 0)])


def test_joint_rmse_per_joint_and_overall():
    errors = {
        "a_deg": np.array([3.0, 4.0]),
        "b_deg": np.array([0.0, 0.0]),
        "root_trans_mm": np.array([100.0, 100.0]),
    }
    per, overall = m.joint_rmse_deg(errors)
    assert per == {"a_deg": pytest.approx(np.sqrt(12.5)), "b_deg": 0.0}
    assert overall == pytest.approx(np.sqrt(25.0 / 4))  # (9 + 16 + 0 + 0) / 4


def test_mpjpe_and_root_relative():
    true = np.zeros((1, 2, 3))
    true[0, 1] = [1.0, 0.0, 0.0]
    est = true + np.array([0.01, 0.0, 0.0])  # whole body shifted by 10 mm
    np.testing.assert_allclose(m.mpjpe_mm(est, true), [10.0])
    rel = m.mpjpe_mm(m.root_relative(est, 0), m.root_relative(true, 0))
    np.testing.assert_allclose(rel, [0.0], atol=1e-12)
    est2 = true.copy()
    est2[0, 1] = [1.0, 0.006, 0.008]  # one joint off by 10 mm
    np.testing.assert_allclose(m.mpjpe_mm(est2, true), [5.0])
    # root-relative over the non-root joint only: the field's convention
    rel = m.mpjpe_mm(m.root_relative(est2, 0)[:, 1:], m.root_relative(true, 0)[:, 1:])
    np.testing.assert_allclose(rel, [10.0])
    with pytest.raises(ValueError, match="root 2"):
        m.root_relative(true, 2)


def test_procrustes_removes_similarity_transform_exactly():
    rng = np.random.default_rng(1234)
    true = rng.normal(size=(3, 6, 3))
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    est = 1.3 * true @ rot.T + np.array([0.5, -2.0, 1.0])
    np.testing.assert_allclose(m.procrustes_mpjpe_mm(est, true), 0.0, atol=1e-9)
    assert np.all(m.mpjpe_mm(est, true) > 100.0)


def test_procrustes_never_reflects():
    true = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    mirrored = true * np.array([1.0, 1.0, -1.0])
    # a reflection cannot be undone by a rotation: some error remains
    assert m.procrustes_mpjpe_mm(mirrored, true)[0] > 1.0


def test_procrustes_scores_collinear_joints_at_the_optimum():
    """An arm held straight on its limit puts shoulder, elbow and wrist on one line: the
    rotation about it is free, the error is not (the bench's right-arm study hit this)."""
    from scipy.optimize import minimize
    from scipy.spatial.transform import Rotation

    true = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.45, 0.2, 0.05]])  # bent elbow
    straight = np.array([[0.1, 0.2, 0.3], [0.1, 0.5, 0.3], [0.1, 0.75, 0.3]])  # on a line
    got = m.procrustes_mpjpe_mm(straight[None], true[None])[0]

    def aligned(x):  # rotation vector, scale, translation
        return x[3] * Rotation.from_rotvec(x[:3]).apply(straight) + x[4:]

    rng = np.random.default_rng(0)
    starts = [np.r_[rng.normal(size=3), 1.0, 0.0, 0.0, 0.0] for _ in range(5)]
    fits = [minimize(lambda x: np.sum((aligned(x) - true) ** 2), x0, tol=1e-12) for x0 in starts]
    best = min(fits, key=lambda f: f.fun).x
    want = 1000 * np.mean(np.linalg.norm(aligned(best) - true, axis=1))
    assert np.isfinite(got) and got > 1.0  # the bend cannot be aligned away
    np.testing.assert_allclose(got, want, rtol=1e-5)
    with pytest.raises(ValueError, match="degenerate"):
        m.umeyama(straight, true, with_scale=True)  # the transform itself stays undetermined
    assert np.isnan(m.procrustes_mpjpe_mm(np.zeros((1, 3, 3)), true[None])[0])


def test_site_error_components_one_plane_and_a_curve():
    true = np.zeros((2, 3))
    est = np.array([[0.003, 0.0, 0.004], [0.0, 0.0, 0.0]])
    up = np.tile([0.0, 0.0, 2.0], (2, 1))  # need not be unit
    out = m.site_error_components_mm(est, true, up)
    np.testing.assert_allclose(out["total_mm"], [5.0, 0.0])
    np.testing.assert_allclose(out["normal_mm"], [4.0, 0.0])
    np.testing.assert_allclose(out["parallel_mm"], [3.0, 0.0])
    # two constraint normals (z and x): only the y component is free
    est3 = np.array([[0.001, 0.002, 0.002]])
    normals = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    out = m.site_error_components_mm(est3, np.zeros((1, 3)), normals)
    np.testing.assert_allclose(out["normal_mm"], [np.sqrt(5.0)])
    np.testing.assert_allclose(out["parallel_mm"], [2.0])
    np.testing.assert_allclose(out["total_mm"], [3.0])


def test_constraint_violation_against_true_locus():
    plane = Plane([0.0, 0.0, 1.0], 1.0)
    pts = np.array([[5.0, 5.0, 1.0], [0.0, 0.0, 1.02], [0.0, 0.0, 0.99]])
    np.testing.assert_allclose(m.constraint_violation_mm(pts, plane), [0.0, 20.0, 10.0], atol=1e-9)
    curve = Curve(Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5), plane)
    pts = np.array([[0.53, 0.0, 1.04]])  # 30 mm radial, 40 mm vertical
    np.testing.assert_allclose(m.constraint_violation_mm(pts, curve), [50.0], atol=1e-9)


def test_reprojection_error_px():
    cam = Camera(
        np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]]), np.eye(3), np.zeros(3), 100, 80
    )
    true = np.array([[[0.0, 0.0, 2.0], [0.2, 0.0, 2.0]]])
    est = true + np.array([0.02, 0.0, 0.0])  # 2 cm at 2 m depth, f = 100 → 1 px
    np.testing.assert_allclose(m.reprojection_error_px(est, true, cam), [1.0], atol=1e-12)


def test_acceleration_error_is_the_second_difference_per_frame():
    f = np.arange(5.0)
    true = np.zeros((5, 1, 3))
    est = np.zeros((5, 1, 3))
    est[:, 0, 0] = 0.5 * 0.004 * f**2  # 4 mm/frame² along x
    out = m.acceleration_error_mm_per_frame2(est, true)
    assert np.isnan(out[0]) and np.isnan(out[-1])
    np.testing.assert_allclose(out[1:-1], 4.0, rtol=1e-9)
    # a constant-velocity error has no acceleration error
    est[:, 0, 0] = 0.003 * f
    np.testing.assert_allclose(m.acceleration_error_mm_per_frame2(est, true)[1:-1], 0.0, atol=1e-9)


def test_jitter_is_the_third_difference_of_the_estimate():
    f = np.arange(6.0)
    est = np.zeros((6, 2, 3))
    est[:, 0, 2] = 0.002 * f**3 / 6  # jerk 2 mm/frame³ on one of two joints
    est[:, 1, 0] = 0.5 * 0.01 * f**2  # constant acceleration: no jerk
    out = m.jitter_mm_per_frame3(est)
    assert np.all(np.isnan(out[:3]))
    np.testing.assert_allclose(out[3:], 1.0, rtol=1e-9)  # mean over the two joints


def test_site_slide_is_the_tangential_velocity_error():
    # truth glides along x on the plane z = 0; the estimate also moves 3 mm in y and 4 mm in
    # z per frame: only the y part slides along the surface
    f = np.arange(4.0)[:, None]
    true = f * np.array([[0.01, 0.0, 0.0]])
    est = true + f * np.array([[0.0, 0.003, 0.004]])
    up = np.tile([0.0, 0.0, 1.0], (4, 1))
    out = m.site_slide_mm_per_frame(est, true, up)
    assert np.isnan(out[0])
    np.testing.assert_allclose(out[1:], 3.0, rtol=1e-9)
    # a site at rest in the truth (a planted foot): its own tangential speed
    rest = np.zeros((4, 3))
    np.testing.assert_allclose(m.site_slide_mm_per_frame(est - true, rest, up)[1:], 3.0)


def _rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_umeyama_recovers_rigid_and_similarity_transforms():
    rng = np.random.default_rng(1234)
    src = rng.normal(size=(20, 3))
    rot, trans = _rot_z(0.4), np.array([1.0, -2.0, 0.5])
    r, t, s = m.umeyama(src, src @ rot.T + trans, with_scale=False)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(t, trans, atol=1e-12)
    assert s == 1.0
    r, t, s = m.umeyama(src, 2.5 * src @ rot.T + trans, with_scale=True)
    assert s == pytest.approx(2.5)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    line = np.outer(np.arange(5.0), [1.0, 2.0, 0.0])  # collinear: rotation about it is free
    with pytest.raises(ValueError, match="degenerate"):
        m.umeyama(line, line, with_scale=False)


def test_ate_removes_the_alignment_and_only_sim3_removes_scale():
    rng = np.random.default_rng(1234)
    true = rng.normal(size=(30, 3))
    est = 1.1 * true @ _rot_z(0.3).T + np.array([0.2, 0.0, -0.1])
    se3 = m.absolute_trajectory_error_mm(est, true, with_scale=False)
    sim3 = m.absolute_trajectory_error_mm(est, true, with_scale=True)
    np.testing.assert_allclose(sim3, 0.0, atol=1e-9)
    assert np.sqrt(np.mean(se3**2)) > 10.0  # a 10 % scale error is left after SE(3)
    # a 5 mm error on one pose of an otherwise exact trajectory: the alignment spreads it,
    # the RMSE over frames can only shrink (Umeyama minimises the sum of squares)
    est = true.copy()
    est[7] += [0.005, 0.0, 0.0]
    se3 = m.absolute_trajectory_error_mm(est, true, with_scale=False)
    assert 0 < np.sqrt(np.mean(se3**2)) <= 5.0 / np.sqrt(30)
    est[3] = np.nan  # left out of the alignment and NaN in the result
    out = m.absolute_trajectory_error_mm(est, true, with_scale=False)
    assert np.isnan(out[3]) and np.all(np.isfinite(np.delete(out, 3)))
    still = np.zeros((30, 3))  # a trajectory at rest does not determine the alignment
    assert np.all(np.isnan(m.absolute_trajectory_error_mm(est, still, with_scale=False)))


def test_rpe_compares_relative_motions_in_their_own_frames():
    t = 4
    true_pos = np.outer(np.arange(t), [0.01, 0.0, 0.0])  # 10 mm/frame along world x
    true_rot = np.tile(np.eye(3), (t, 1, 1))
    # the estimate is the truth seen from a frame turned 90° about z and moved: no error
    rot = _rot_z(np.pi / 2)
    est_pos = true_pos @ rot.T + np.array([1.0, 2.0, 3.0])
    est_rot = np.einsum("ij,tjk->tik", rot, true_rot)
    out = m.relative_pose_error_mm(est_pos, est_rot, true_pos, true_rot)
    assert np.isnan(out[0])
    np.testing.assert_allclose(out[1:], 0.0, atol=1e-9)
    # the same positions but an orientation turned by 90° about z: the 10 mm step is seen
    # along local −y instead of +x, |(0, −10) − (10, 0)| = 10√2 mm
    bad_rot = np.tile(_rot_z(np.pi / 2), (t, 1, 1))
    out = m.relative_pose_error_mm(true_pos, bad_rot, true_pos, true_rot)
    np.testing.assert_allclose(out[1:], 10.0 * np.sqrt(2.0), rtol=1e-9)
    with pytest.raises(ValueError, match="delta"):
        m.relative_pose_error_mm(true_pos, true_rot, true_pos, true_rot, delta=0)


def test_joint_errors_refuses_colliding_names():
    q = np.zeros((1, 8))
    q[:, 3] = 1.0
    with pytest.raises(ValueError, match="rename one of the joints"):
        m.joint_errors(q, q, [("spine", "free", 0), ("spine_rot", "hinge", 7)])


def test_first_lost_frame():
    assert m.first_lost_frame([1.0, np.nan, 5.0, 200.0, 3.0], 100.0) == 3
    assert m.first_lost_frame([1.0, 2.0], 100.0) == -1
    assert m.first_lost_frame([100.0], 100.0) == -1  # strictly greater


def test_time_per_frame_ms():
    np.testing.assert_allclose(m.time_per_frame_ms([0.001, 0.25]), [1.0, 250.0])


def test_surface_errors_plane_with_flipped_normal():
    true = Plane([0.0, 0.0, 1.0], 1.0)
    tilt = np.radians(5.0)
    est = Plane([0.0, -np.sin(tilt), -np.cos(tilt)], -1.01)  # same side-flipped, 10 mm off
    err = m.surface_errors(est, true)
    assert err["normal_angle_deg"] == pytest.approx(5.0)
    assert err["offset_mm"] == pytest.approx(10.0)


def test_surface_errors_cylinder_sphere_and_curve():
    true = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.8)
    est = Cylinder([0.0, 0.03, 5.0], [0.0, 0.0, -1.0], 0.79)  # 30 mm off axis, along the axis free
    err = m.surface_errors(est, true)
    assert err == pytest.approx({"axis_angle_deg": 0.0, "axis_offset_mm": 30.0, "radius_mm": 10.0})
    s = m.surface_errors(Sphere([0.0, 0.0, 0.004], 1.003), Sphere([0.0, 0.003, 0.0], 1.0))
    assert s == pytest.approx({"center_mm": 5.0, "radius_mm": 3.0})
    plane = Plane([0.0, 0.0, 1.0], 1.0)
    c = m.surface_errors(Curve(Plane([0.0, 0.0, 1.0], 1.002), est), Curve(true, plane))
    assert c == pytest.approx(
        {
            "a_axis_angle_deg": 0.0,
            "a_axis_offset_mm": 30.0,
            "a_radius_mm": 10.0,
            "b_normal_angle_deg": 0.0,
            "b_offset_mm": 2.0,
        }
    )
    with pytest.raises(ValueError, match="same type"):
        m.surface_errors(plane, true)


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="same shape"):
        m.mpjpe_mm(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match=r"\(T, J, 3\)"):
        m.mpjpe_mm(np.zeros((2, 3)), np.zeros((2, 3)))
