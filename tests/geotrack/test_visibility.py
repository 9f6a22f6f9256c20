"""Model pixels from the rendered segmentation and depth lie on the model's surface."""

import numpy as np
import pytest

import geotrack
from geotrack.visibility import ModelRenderer, eroded_labels
from tests.geotrack.conftest import ARM_Q0


def _capsule_distance(local, a, b, radius):
    ab = np.asarray(b, float) - a
    s = np.clip((local - a) @ ab / (ab @ ab), 0, 1)
    return np.linalg.norm(local - (a + s[:, None] * ab), axis=1) - radius


@pytest.mark.parametrize("shift", [0.0, 7.0])
def test_back_projected_pixels_lie_on_the_capsules(arm, arm_camera, shift):
    # an off-centre principal point and fx != fy check the frustum built from K
    K = arm_camera.K.copy()
    K[0, 2] += shift
    K[0, 0] *= 1.0 + shift / 100
    cam = geotrack.Camera(K, arm_camera.R, arm_camera.t, 160, 120)
    r = ModelRenderer(arm, cam)
    try:
        pts, uv, z, geom, depth = r.visible_points(ARM_Q0, erosion_px=1)
    finally:
        r.close()
    assert len(pts) > 800
    xpos, xmat = arm.body_poses(ARM_Q0)
    np.testing.assert_allclose(cam.project(pts.world(xpos, xmat)), uv, atol=1e-9)
    capsules = {"upper": ([0, 0, 0], [0.3, 0, 0], 0.05), "lower": ([0, 0, 0], [0.25, 0, 0], 0.04)}
    for name, (a, b, rad) in capsules.items():
        sel = pts.geom == arm.model.geom(name).id
        d = _capsule_distance(pts.local[sel], np.asarray(a, float), b, rad)
        # measured: mean 0.2 mm, max 0.55 mm (depth-buffer precision at 0.8 m); a 1 px
        # principal-point error puts them up to 4.2 mm (mean 1.3 mm) off the surface
        assert np.abs(d).max() < 1.5e-3
    assert np.all(np.isinf(depth[geom < 0]))


def test_erosion_removes_boundary_pixels():
    labels = -np.ones((10, 10), np.int32)
    labels[2:8, 2:5] = 0
    labels[2:8, 5:8] = 1
    keep = eroded_labels(labels, 1)
    assert keep.sum() == 4 * 1 * 2  # each 6x3 block keeps its 4x1 interior
    assert np.array_equal(eroded_labels(labels, 0), labels >= 0)


def _eroded_reference(labels, radius):
    """Pixels whose (2r+1)² neighbourhood (outside the image: no label) is its own label ≥ 0."""
    H, W = labels.shape
    pad = np.pad(labels, radius, constant_values=-1)
    keep = labels >= 0
    for dv in range(2 * radius + 1):
        for du in range(2 * radius + 1):
            keep &= pad[dv : dv + H, du : du + W] == labels
    return keep


@pytest.mark.parametrize("top", [3, 300, 70000])
def test_erosion_matches_the_neighbourhood_rule(top):
    # random label images at the image border, labels beyond uint8 / uint16 and other
    # negative labels than -1: the box and the small integer types change nothing
    rng = np.random.default_rng(1234)
    for _ in range(60):
        h, w = rng.integers(1, 30, 2)
        labels = rng.integers(-3, top, (h, w)).astype(np.int32)
        labels[rng.random((h, w)) < 0.5] = -1
        for radius in (1, 2):
            assert np.array_equal(eroded_labels(labels, radius), _eroded_reference(labels, radius))
    assert not eroded_labels(-np.ones((5, 4), np.int32), 1).any()


def test_gl_context_failure_names_the_backends(arm, arm_camera, monkeypatch):
    import mujoco

    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "GLContext", broken)
    offsamples = int(arm.model.vis.quality.offsamples)
    with pytest.raises(RuntimeError, match="off-screen OpenGL context.*libosmesa6"):
        ModelRenderer(arm, arm_camera)
    assert int(arm.model.vis.quality.offsamples) == offsamples  # the model is left as it was


def test_closing_one_renderer_leaves_another_intact(arm, arm_camera):
    # Each renderer has its own GL context: freeing one while the other's is current must
    # not touch the other's buffers (both contexts number their objects alike).
    first = ModelRenderer(arm, arm_camera)
    second = ModelRenderer(arm, arm_camera)
    try:
        geom, depth = second.geoms_and_depth(ARM_Q0)
        first.close()
        geom_after, depth_after = second.geoms_and_depth(ARM_Q0)
    finally:
        first.close()
        second.close()
    assert (geom >= 0).sum() > 800
    np.testing.assert_array_equal(geom_after, geom)
    np.testing.assert_array_equal(depth_after, depth)
