"""BodyModel.from_file / from_spec: MJCF files with meshes in a subfolder and includes."""

import mujoco
import numpy as np
import pytest

import geotrack
from geotrack.visibility import ModelRenderer
from tests.geotrack.conftest import look_at, render_clip
from tests.geotrack.model_files import Q0, mesh_motion, write_mesh_model


@pytest.fixture
def model_path(tmp_path):
    return write_mesh_model(tmp_path / "model")


@pytest.fixture(scope="module")
def camera():
    return look_at([0.2, -0.7, 0.25], [0.2, 0.0, 0.0], 160, 120)


def test_from_file_resolves_meshes_and_includes(model_path):
    model = geotrack.BodyModel.from_file(model_path)
    assert model.body_names == ["upper", "hand"]
    assert model.joint_names == ["shoulder_yaw", "shoulder_pitch", "wrist"]
    assert model.site_names == ["tip"]
    assert model.model.nmesh == 1
    assert model.model.geom("hand").type[0] == mujoco.mjtGeom.mjGEOM_MESH
    # the tip is 0.3 m (upper) + 0.11 m (hand) out along x at the zero pose
    np.testing.assert_allclose(model.site_positions(np.zeros(3), ["tip"])[0], [0.41, 0, 0])


def test_from_file_accepts_a_path_string_and_tracked_joints(model_path):
    model = geotrack.BodyModel.from_file(str(model_path), tracked_joints=["wrist"])
    assert model.tracked_joints == ("wrist",) and model.n_dofs == 1


def test_from_spec_compiles_an_edited_spec(model_path):
    spec = mujoco.MjSpec.from_file(str(model_path))
    spec.body("hand").add_site(name="knuckle", pos=[0.05, 0.0, 0.03])
    model = geotrack.BodyModel.from_spec(spec)
    assert "knuckle" in model.site_names


def test_from_spec_refuses_other_types(model_path):
    with pytest.raises(geotrack.GeoTrackError, match="MjSpec.*BodyModel\\(model\\)"):
        geotrack.BodyModel.from_spec(mujoco.MjModel.from_xml_path(str(model_path)))


def test_mesh_geoms_give_visible_model_points(model_path, camera):
    model = geotrack.BodyModel.from_file(model_path)
    renderer = ModelRenderer(model, camera)
    try:
        points, uv, depth, geom_image, _ = renderer.visible_points(Q0)
    finally:
        renderer.close()
    hand = model.model.geom("hand").id
    on_mesh = points.geom == hand
    assert on_mesh.sum() > 50  # measured 125 at 160x120
    # the points on the mesh lie on the box surface in the hand's frame (geom at +6 cm)
    local = points.local[on_mesh] - [0.06, 0.0, 0.0]
    outside = np.max(np.abs(local) / [0.05, 0.04, 0.03], axis=1)
    assert np.all(np.abs(outside - 1.0) < 0.1)  # within a tenth of a half size of a face


@pytest.mark.slow
def test_a_mesh_model_from_files_tracks_a_short_clip(model_path, camera):
    model = geotrack.BodyModel.from_file(model_path)
    qpos = mesh_motion(15)
    frames = render_clip(model, camera, qpos)
    result = geotrack.track(frames, camera, model, qpos[0])
    tip = np.stack([model.site_positions(q, ["tip"])[0] for q in qpos])
    est = np.stack([model.site_positions(q, ["tip"])[0] for q in result.qpos])
    err_mm = np.linalg.norm(est - tip, axis=1) * 1000
    travel_mm = np.linalg.norm(tip - tip[0], axis=1).max() * 1000
    # measured 2026-12-15 (15 frames, 160x120, ~5 mm per pixel at the tip), final default
    # tracker: max 11.0 mm (one frame; 3.3-7.0 mm elsewhere) while the tip travels 138 mm;
    # bar 1.5x (the first measurement, with the earlier default, was 7.1 mm)
    assert err_mm.max() < 16.5
    assert travel_mm > 50
    assert result.status is geotrack.TrackStatus.OK


@pytest.mark.parametrize("asset", ["meshes/box.obj", "parts/hand.xml"])
def test_a_missing_asset_or_include_is_named_by_its_path(model_path, asset):
    missing = model_path.parent / asset
    missing.unlink()
    with pytest.raises(geotrack.GeoTrackError) as info:
        geotrack.BodyModel.from_file(model_path)
    message = str(info.value)
    assert f"missing asset {str(missing)!r}" in message and "\n" not in message


def test_a_missing_model_file_is_named(tmp_path):
    with pytest.raises(geotrack.GeoTrackError, match="nope.xml.*does not exist"):
        geotrack.BodyModel.from_file(tmp_path / "nope.xml")


def test_from_xml_of_a_file_with_assets_points_to_from_file(model_path):
    with pytest.raises(geotrack.GeoTrackError, match="BodyModel.from_file\\(path\\)"):
        geotrack.BodyModel.from_xml(model_path.read_text())


def test_from_xml_of_a_path_points_to_from_file(model_path):
    with pytest.raises(geotrack.GeoTrackError, match="from_file"):
        geotrack.BodyModel.from_xml(str(model_path))


def test_an_invalid_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='sphere'/></body></worldbody>")
    with pytest.raises(geotrack.GeoTrackError) as info:
        geotrack.BodyModel.from_file(bad)
    assert str(bad) in str(info.value) and "\n" not in str(info.value)
