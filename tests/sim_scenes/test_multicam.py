"""sim_scenes.render(n_cameras=N): several cameras around the subject (issue 11, item 3)."""

import numpy as np
import pytest

import sim_scenes
from geotrack.errors import GeoTrackError
from sim_scenes import _cache
from sim_scenes.sequence import Sequence, read_metadata


@pytest.fixture(scope="module")
def ski_views(scene_cache):
    one = sim_scenes.render("ski", n_frames=6, width=160, height=120)
    three = sim_scenes.render("ski", n_frames=6, width=160, height=120, n_cameras=3)
    return one, three


def test_views_and_cameras(ski_views):
    one, three = ski_views
    assert len(one.views) == len(one.cameras) == 1 and one.views[0] is one.frames
    assert len(three.views) == len(three.cameras) == 3
    assert three.frames is three.views[0] and three.camera is three.cameras[0]
    assert all(v.shape == (6, 120, 160, 3) and v.dtype == np.uint8 for v in three.views)
    assert np.array_equal(three.views[0], one.frames)  # view 0 is the one-camera render
    c0 = three.cameras[0].center
    root = three.qpos[:, :3]
    for cam, view in zip(three.cameras[1:], three.views[1:], strict=True):
        assert np.linalg.norm(cam.center - c0) > 1.0  # another place
        uv = cam.project(root)  # the subject is in view in every frame
        assert np.all((uv >= 0) & (uv < [cam.width, cam.height]))
        assert not np.array_equal(view, three.frames)
    # the same distance from the subject's path as the first camera, within 25 %
    d = [np.linalg.norm(root.mean(0) - c.center) for c in three.cameras]
    assert max(d) < 1.25 * min(d)


def test_one_camera_keeps_its_cache_key_and_file(ski_views, tmp_path):
    one, three = ski_views
    config = {k: one.config[k] for k in _cache.KEY_FIELDS}
    assert _cache.key({**config, "n_cameras": 1}) == _cache.key(config)
    assert _cache.key({**config, "n_cameras": 3}) != _cache.key(config)
    assert "extra_cameras" not in one.metadata() and "n_cameras" not in one.config
    path = three.save(tmp_path / "three.npz")
    back = Sequence.load(path)
    assert len(back.views) == 3
    for a, b in zip(back.views, three.views, strict=True):
        assert np.array_equal(a, b)
    for a, b in zip(back.cameras, three.cameras, strict=True):
        assert np.allclose(a.K, b.K) and np.allclose(a.R, b.R) and np.allclose(a.t, b.t)
    assert read_metadata(path)["config"]["n_cameras"] == 3


def test_noise_draws_each_view_and_keeps_view_0(ski_views):
    one, three = ski_views
    noisy1 = sim_scenes.render("ski", n_frames=6, width=160, height=120, noise_sigma=4.0)
    noisy = sim_scenes.render(
        "ski", n_frames=6, width=160, height=120, noise_sigma=4.0, n_cameras=3
    )
    assert np.array_equal(noisy.views[0], noisy1.frames)
    for clean, v in zip(three.views[1:], noisy.views[1:], strict=True):
        assert 2.0 < np.std(v.astype(float) - clean) < 6.0


@pytest.mark.parametrize("n", [0, 5, 1.5])
def test_n_cameras_is_checked(n):
    with pytest.raises(GeoTrackError, match="n_cameras must be"):
        sim_scenes.render("ski", n_frames=2, width=32, height=24, n_cameras=n)


@pytest.mark.parametrize("seed", [0, 7])
def test_door_cameras_see_the_person_past_the_wall(scene_cache, seed):
    # The wall beside the door hid the person from the default +90° camera (the tracker's
    # model does not know the wall); no door camera's line of sight to the person's pelvis
    # and head, and the first two cameras' to the gripping hand, passes through a wall, at
    # the first and the last frame (a ray from the camera centre hits no static geom first;
    # the door leaf, which moves, is left out of the rays).
    import mujoco

    seq = sim_scenes.render("door", seed=seed, n_frames=100, width=160, height=120, n_cameras=4)
    scene = mujoco.MjModel.from_xml_string(seq.scene_xml)
    person = mujoco.MjModel.from_xml_string(seq.body_xml)
    data = mujoco.MjData(scene)
    leaf = int(scene.jnt_bodyid[scene.joint("door_hinge").id])  # the door leaf's body
    for t in (0, len(seq.qpos) - 1):
        for j in range(person.njnt):  # the body's pose, joint by joint, into the scene
            a, n = person.jnt_qposadr[j], {0: 7, 1: 4}.get(int(person.jnt_type[j]), 1)
            b = scene.joint(person.joint(j).name).qposadr[0]
            data.qpos[b : b + n] = seq.qpos[t][a : a + n]
        mujoco.mj_kinematics(scene, data)
        for k, cam in enumerate(seq.cameras):
            for name in ("pelvis", "head", "hand_r") if k < 2 else ("pelvis", "head"):
                vec = data.xpos[scene.body(name).id] - cam.center
                geom = np.array([-1], np.int32)
                mujoco.mj_ray(
                    scene, data, cam.center, vec / np.linalg.norm(vec), None, 1, leaf, geom
                )
                hit = scene.geom_bodyid[geom[0]]
                assert geom[0] >= 0 and scene.body_weldid[hit] != 0, (
                    f"seed {seed}, frame {t}, camera {k}: the ray to {name} hits "
                    f"{scene.body(hit).name}"
                )
