"""render_motion on tiny user MJCF: segmentation, depth, albedo, noise, environment joints,
and bad input."""

import mujoco
import numpy as np
import pytest

import sim_scenes
from geotrack import GeoTrackError
from sim_scenes import body
from sim_scenes._render import look_at

# A free block (flat albedo) with a hinged flap, over a floor; the camera looks along -x at
# the block's +x face, which is perpendicular to the optical axis at 2.0 m.
USER_XML = """
<mujoco model="user">
  <worldbody>
    <light directional="true" dir="0 0 -1" diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="5 5 0.1" rgba="0.9 0.9 0.9 1"/>
    <body name="block" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="block" type="box" size="0.2 0.3 0.3" rgba="0.5 0.25 0.75 1"/>
      <body name="flap" pos="0 0 0.3">
        <joint name="flap_hinge" type="hinge" axis="1 0 0" range="-90 90"/>
        <geom name="flap" type="box" pos="0 0 0.1" size="0.05 0.2 0.1" rgba="0.2 0.6 0.2 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
W, H = 96, 72


def _camera():
    return look_at([2.2, 0.0, 1.0], [0.0, 0.0, 1.0], fovy=45.0, width=W, height=H)


def _qpos(T=3):
    model = mujoco.MjModel.from_xml_string(USER_XML)
    q = np.tile(model.qpos0, (T, 1))
    q[:, model.joint("flap_hinge").qposadr[0]] = np.linspace(0.0, 0.6, T)
    return q


def test_segmentation_depth_and_albedo():
    seq = sim_scenes.render_motion(USER_XML, _qpos(), _camera(), shading=False)
    model = mujoco.MjModel.from_xml_string(seq.body_xml)
    cy, cx = H // 2, W // 2
    assert seq.segmentation[0, cy, cx] == model.body("block").id
    assert seq.segmentation[0, H - 1, cx] == -1  # the floor belongs to the world body
    assert np.isinf(seq.depth[0, 0, 0]) and seq.segmentation[0, 0, 0] == -1  # background
    # The +x face is at x = 0.2, the camera at x = 2.2: z-depth 2.0 m. docs/facts.md gives a
    # 0.2 mm median depth error against mj_ray; 1 mm bound.
    assert abs(seq.depth[0, cy, cx] - 2.0) < 1e-3
    # Pure albedo: ambient 1, no diffuse or specular light -> the rgba itself.
    assert np.all(np.abs(seq.frames[0, cy, cx].astype(int) - [128, 64, 191]) <= 1)
    lit = sim_scenes.render_motion(USER_XML, _qpos(), _camera(), shading=True)
    assert not np.array_equal(lit.frames[0, cy, cx], seq.frames[0, cy, cx])
    # The flap moves, the block does not.
    flap = model.body("flap").id
    assert not np.array_equal(seq.segmentation[0] == flap, seq.segmentation[-1] == flap)


def test_camera_written_into_the_model():
    seq = sim_scenes.render_motion(USER_XML, _qpos(1), _camera())
    scene = mujoco.MjModel.from_xml_string(seq.scene_xml)
    data = mujoco.MjData(scene)
    mujoco.mj_forward(scene, data)
    from geotrack import Camera

    cam = Camera.from_mujoco(scene, data, "geotrack_view", W, H)
    assert np.allclose(cam.K, seq.camera.K, atol=1e-9)
    assert np.allclose(cam.R, seq.camera.R, atol=1e-12)
    assert np.allclose(cam.t, seq.camera.t, atol=1e-12)


def test_noise_is_seeded_with_the_requested_sigma():
    clean = sim_scenes.render_motion(USER_XML, _qpos(2), _camera(), shading=False)
    a = sim_scenes.render_motion(
        USER_XML, _qpos(2), _camera(), shading=False, noise_sigma=4.0, noise_seed=3
    )
    b = sim_scenes.render_motion(
        USER_XML, _qpos(2), _camera(), shading=False, noise_sigma=4.0, noise_seed=3
    )
    c = sim_scenes.render_motion(
        USER_XML, _qpos(2), _camera(), shading=False, noise_sigma=4.0, noise_seed=4
    )
    assert np.array_equal(a.frames, b.frames) and not np.array_equal(a.frames, c.frames)
    diff = (a.frames.astype(float) - clean.frames)[(clean.frames > 15) & (clean.frames < 240)]
    # Unclipped values only (the background is black; 15 levels = 3.75 sigma from 0 and 255);
    # ~9,000 samples estimate the std to ~1 %; rounding adds 1/12 level²; 5 % bound.
    assert diff.size > 5_000
    assert abs(diff.std() - np.hypot(4.0, np.sqrt(1 / 12))) < 0.2


def test_noise_drawn_frame_by_frame_is_the_whole_clip_draw():
    # add_noise draws one frame at a time (memory); the frames must be those of one draw
    # for the whole clip, so that noisy renders and results made before stay the same
    from sim_scenes._render import add_noise

    frames = np.random.default_rng(0).integers(0, 256, (3, 6, 8, 3), dtype=np.uint8)
    whole = frames.astype(np.float32) + np.random.default_rng([7, 0x5EED]).normal(
        0.0, 5.0, frames.shape
    ).astype(np.float32)
    expected = np.clip(np.rint(whole), 0, 255).astype(np.uint8)
    got = add_noise(frames, 5.0, np.random.default_rng([7, 0x5EED]))
    assert got.dtype == np.uint8 and np.array_equal(got, expected)
    assert (got == 0).any() and (got == 255).any()  # the clipping is exercised


def test_a_fractional_noise_sigma_is_warned_about(caplog):
    # 0.02 meant as "2 %" is 0.02 grey levels: it rounds away in uint8 frames
    with caplog.at_level("WARNING", logger="sim_scenes._scene"):
        sim_scenes.render_motion(USER_XML, _qpos(2), _camera(), shading=False, noise_sigma=0.02)
    assert "grey levels of 255" in caplog.text


def test_body_xml_merged_with_environment_joint():
    env = """
    <mujoco model="room">
      <worldbody>
        <geom name="ground" type="plane" size="5 5 0.1" rgba="0.8 0.8 0.8 1"/>
        <body name="panel" pos="0 0.6 1">
          <joint name="panel_hinge" type="hinge" axis="0 0 1" range="-120 120"/>
          <geom name="panel" type="box" pos="0.3 0 0" size="0.3 0.02 0.4" rgba="0.6 0.4 0.2 1"/>
        </body>
      </worldbody>
    </mujoco>
    """
    bxml = body.body_xml()
    model = mujoco.MjModel.from_xml_string(bxml)
    q = np.tile(model.qpos0, (2, 1))
    cam = look_at([4.0, 0.0, 1.2], [0.0, 0.2, 1.0], fovy=50.0, width=W, height=H)
    hinge = np.array([0.0, 1.2])
    seq = sim_scenes.render_motion(env, q, cam, body_xml=bxml, env_qpos={"panel_hinge": hinge})
    assert seq.qpos.shape == (2, model.nq) and seq.joint_names == [
        model.joint(j).name for j in range(model.njnt)
    ]
    labels = set(np.unique(seq.segmentation)) - {-1}
    assert labels <= set(range(1, model.nbody)) and model.body("torso").id in labels
    # the body does not move, so its labels are identical; the panel (environment) swings
    assert np.array_equal(seq.segmentation[0], seq.segmentation[1])
    assert not np.array_equal(seq.frames[0], seq.frames[1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"qpos": np.zeros((3, 5))}, r"qpos must have shape \(T, 8\)"),
        ({"qpos": np.zeros(8)}, r"qpos must have shape \(T, 8\)"),
        ({"scene_xml": "<mujoco><worldbody>"}, "scene_xml is not well-formed"),
        ({"scene_xml": "<robot/>"}, "must have a <mujoco> root"),
        (
            {"scene_xml": USER_XML.replace('type="box"', 'type="cube"', 1)},
            "does not compile",
        ),
        ({"noise_sigma": -1.0}, "noise_sigma must be >= 0"),
        ({"tracked_joints": ["elbow"]}, r"tracked_joints \['elbow'\] are not body joints"),
    ],
)
def test_bad_input(kwargs, match):
    args = {"scene_xml": USER_XML, "qpos": _qpos(1), "camera": _camera()}
    args.update(kwargs)
    with pytest.raises(GeoTrackError, match=match):
        sim_scenes.render_motion(
            args.pop("scene_xml"), args.pop("qpos"), args.pop("camera"), **args
        )


def test_camera_must_be_renderable():
    cam = _camera()
    K = cam.K.copy()
    K[0, 2] += 3.0
    from geotrack import Camera

    off_centre = Camera(K, cam.R, cam.t, W, H)
    with pytest.raises(GeoTrackError, match="principal point at the image centre"):
        sim_scenes.render_motion(USER_XML, _qpos(1), off_centre)


def test_name_clash_between_scene_and_body():
    bxml = body.body_xml()
    clash = "<mujoco><worldbody><body name='torso'><geom size='0.1'/></body></worldbody></mujoco>"
    q = mujoco.MjModel.from_xml_string(bxml).qpos0[None]
    with pytest.raises(GeoTrackError, match=r"reuses body element names \['torso'\]"):
        sim_scenes.render_motion(clash, q, _camera(), body_xml=bxml)
