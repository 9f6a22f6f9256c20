"""BodyModel: names, validation, integration, and every Jacobian against finite differences."""

import mujoco
import numpy as np
import pytest

import geotrack
from tests.geotrack.conftest import ARM_Q0, ARM_XML, FREE_XML


def _free_q0(body):
    rng = np.random.default_rng(1234)
    q = body.model.qpos0.copy()
    q[:3] = [0.1, -0.2, 0.9]
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    hip = rng.normal(size=4)
    q[7:11] = hip / np.linalg.norm(hip)
    q[11] = -0.7  # knee
    q[12] = 0.05  # slide
    return q


def _fd_point_jacobian(body, q, b, local, eps=1e-6):
    """Central differences of a body-fixed point's world position along each tracked dof."""
    cols = []
    for k in range(body.n_dofs):
        e = np.zeros(body.n_dofs)
        e[k] = eps
        pts = []
        for sign in (1, -1):
            xpos, xmat = body.body_poses(body.integrate(q, sign * e))
            pts.append(xpos[b] + xmat[b] @ local)
        cols.append((pts[0] - pts[1]) / (2 * eps))
    return np.stack(cols, 1)


def test_names_and_shapes(free_body):
    assert free_body.joint_names == ["root", "hip", "knee", "slide"]
    assert free_body.body_names == ["pelvis", "thigh", "shank"]
    assert free_body.site_names == ["top", "heel"]
    assert (free_body.nq, free_body.nv, free_body.n_dofs) == (13, 11, 11)
    assert free_body.body_positions(_free_q0(free_body)).shape == (3, 3)


@pytest.mark.parametrize("body_name", ["pelvis", "thigh", "shank"])
def test_point_jacobians_match_finite_differences(free_body, body_name):
    # free root (world linear, body-frame angular velocity), ball, hinge and slide joints
    q = _free_q0(free_body)
    b = free_body.model.body(body_name).id
    rng = np.random.default_rng(1234)
    local = rng.normal(scale=0.1, size=(4, 3))
    xpos, xmat = free_body.body_poses(q)
    world = xpos[b] + local @ xmat[b].T
    J = free_body.point_jacobians(q, np.full(4, b), world)
    for i in range(4):
        np.testing.assert_allclose(J[i], _fd_point_jacobian(free_body, q, b, local[i]), atol=1e-8)


def test_site_jacobians_match_finite_differences(free_body):
    q = _free_q0(free_body)
    p, J = free_body.site_jacobians(q, ["top", "heel"])
    eps = 1e-6
    for k in range(free_body.n_dofs):
        e = np.zeros(free_body.n_dofs)
        e[k] = eps
        fd = (
            free_body.site_positions(free_body.integrate(q, e), ["top", "heel"])
            - free_body.site_positions(free_body.integrate(q, -e), ["top", "heel"])
        ) / (2 * eps)
        np.testing.assert_allclose(J[:, :, k], fd, atol=1e-8)
    np.testing.assert_allclose(p, free_body.site_positions(q, ["top", "heel"]))


def test_untracked_joints_are_dropped_and_held():
    body = geotrack.BodyModel.from_xml(ARM_XML, tracked_joints=["shoulder_yaw", "elbow"])
    assert body.n_dofs == 2
    q = body.integrate(ARM_Q0, [0.1, -0.2])
    np.testing.assert_allclose(q - ARM_Q0, [0.1, 0, -0.2, 0, 0])
    _, J = body.site_jacobians(ARM_Q0, ["palm"])
    full = geotrack.BodyModel.from_xml(ARM_XML)
    _, Jfull = full.site_jacobians(ARM_Q0, ["palm"])
    np.testing.assert_allclose(J, Jfull[:, :, [0, 2]])


def test_integrate_uses_body_frame_angular_velocity_for_free_root(free_body):
    q = _free_q0(free_body)
    w = np.zeros(free_body.n_dofs)
    w[3] = 0.2  # rotation about the pelvis' own x axis
    q1 = free_body.integrate(q, w)
    expected = q[3:7].copy()
    mujoco.mju_quatIntegrate(expected, np.array([0.2, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(q1[3:7], expected, atol=1e-12)
    assert np.isclose(np.linalg.norm(q1[3:7]), 1.0)
    np.testing.assert_allclose(free_body.difference(q1, q), w, atol=1e-10)


def test_joint_limits_are_clipped(arm):
    q = arm.integrate(ARM_Q0, [10.0, 0, 0, 0, 0])
    assert q[0] == pytest.approx(2.0)  # shoulder_yaw range is [-2, 2]


def test_bad_inputs_raise_clear_errors(arm):
    with pytest.raises(geotrack.GeoTrackError, match="unknown joint name.*valid joints"):
        geotrack.BodyModel.from_xml(ARM_XML, tracked_joints=["knee"])
    with pytest.raises(geotrack.GeoTrackError, match="not a valid MJCF"):
        geotrack.BodyModel.from_xml("<mujoco><worldbody><body><bad/></body></worldbody></mujoco>")
    with pytest.raises(geotrack.GeoTrackError, match="use BodyModel.from_file\\(path\\)"):
        geotrack.BodyModel.from_xml("model.xml")
    with pytest.raises(geotrack.GeoTrackError, match=r"shape \(5,\)"):
        arm.body_positions(np.zeros(4))
    with pytest.raises(geotrack.GeoTrackError, match="unknown site.*'palm'"):
        arm.site_positions(ARM_Q0, ["grip"])
    with pytest.raises(geotrack.GeoTrackError, match="tracked dofs"):
        arm.integrate(ARM_Q0, np.zeros(3))


def test_free_xml_compiles_standalone():
    assert geotrack.BodyModel.from_xml(FREE_XML).model.nbody == 4


@pytest.mark.parametrize(
    "xml",
    [
        "<mujoco><worldbody/></mujoco>",
        '<mujoco><worldbody><body><geom size="0.1"/></body></worldbody></mujoco>',
    ],
    ids=["empty", "no-joints"],
)
def test_a_model_without_joints_is_refused_at_load(xml):
    # before: accepted (nq = 0), then "covers no pixels" from track
    with pytest.raises(geotrack.GeoTrackError, match=r"no joints \(nq = 0\): nothing to track"):
        geotrack.BodyModel.from_xml(xml)


@pytest.mark.parametrize("tracked", [[], ()])
def test_an_empty_tracked_joints_list_is_refused(tracked):
    # before: accepted, nothing moved, status OK
    with pytest.raises(geotrack.GeoTrackError, match="tracked_joints is empty.*shoulder_yaw"):
        geotrack.BodyModel.from_xml(ARM_XML, tracked_joints=tracked)


@pytest.mark.parametrize(("joint", "start"), [("root", 3), ("hip", 7)])
def test_a_zero_quaternion_is_refused_naming_the_joint(free_body, joint, start):
    q = _free_q0(free_body)
    q[start : start + 4] = 0.0
    with pytest.raises(geotrack.GeoTrackError, match=rf"q0: joint '{joint}' has a zero quat"):
        free_body.check_qpos(q, "q0")


def test_a_non_unit_quaternion_is_normalised_and_a_unit_one_kept_bit_for_bit(free_body):
    q = _free_q0(free_body)
    np.testing.assert_array_equal(free_body.check_qpos(q), q)
    scaled = q.copy()
    scaled[3:7] *= 3.0
    scaled[7:11] *= 0.5
    got = free_body.check_qpos(scaled)
    np.testing.assert_allclose(got, q, atol=1e-15)
    assert scaled[3] == 3.0 * q[3]  # the caller's array is left alone
    np.testing.assert_allclose(  # what MuJoCo's kinematics made of it anyway
        free_body.body_positions(scaled), free_body.body_positions(q), atol=1e-12
    )


def test_a_zero_quaternion_q0_stops_track_before_any_frame(free_body):
    q = _free_q0(free_body)
    q[3:7] = 0.0
    K = np.array([[50.0, 0, 15.5], [0, 50, 11.5], [0, 0, 1]])
    cam = geotrack.Camera(K, np.eye(3), [0, 0, 3.0], 32, 24)
    with pytest.raises(geotrack.GeoTrackError, match="joint 'root' has a zero quaternion"):
        geotrack.track(np.zeros((2, 24, 32, 3), np.uint8), cam, free_body, q)
