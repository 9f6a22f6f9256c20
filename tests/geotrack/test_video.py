"""geotrack.video: streamed frame reading, H.264 / mp4v writing, the overlay."""

import cv2
import numpy as np
import pytest

from geotrack import GeoTrackError
from geotrack.video import (
    STATUS_COLORS,
    Overlay,
    VideoWriter,
    error_colors,
    open_frames,
    write_video,
)
from tests.geotrack.conftest import ARM_Q0


def _frames(n=7, h=48, w=64):
    rng = np.random.default_rng(1234)
    base = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return [np.roll(base, i, axis=1) for i in range(n)]


def _count(path):
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    cap.release()
    return n, size


@pytest.mark.parametrize("codec", ["h264", "mp4v"])
def test_written_videos_open_in_opencv_with_every_frame(tmp_path, codec):
    frames = _frames()
    with VideoWriter(tmp_path / "v.mp4", 30.0, codec=codec) as writer:
        for f in frames:
            writer.write(f)
    assert writer.codec_used == codec
    assert _count(tmp_path / "v.mp4") == (len(frames), (64, 48))
    back = np.stack(list(open_frames(tmp_path / "v.mp4")))
    assert back.shape == (len(frames), 48, 64, 3)


def test_high_quality_h264_is_close_to_the_frames(tmp_path):
    frames = np.stack(_frames())
    write_video(tmp_path / "v.mp4", frames, 30.0, crf=0)
    back = np.stack(list(open_frames(tmp_path / "v.mp4")))
    grey = [
        np.stack([cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in x]).astype(float)
        for x in (frames, back)
    ]
    # measured 2026-12-15: 1.66 grey levels RMS (RGB -> yuv420p -> RGB) on random noise; 1.5x
    assert np.sqrt(np.mean((grey[0] - grey[1]) ** 2)) < 2.5


def test_odd_sizes_are_padded_to_even(tmp_path):
    write_video(tmp_path / "v.mp4", [f[:47, :63] for f in _frames()], 30.0)
    assert _count(tmp_path / "v.mp4") == (7, (64, 48))


def test_an_error_while_writing_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError), VideoWriter(tmp_path / "v.mp4", 30.0) as writer:
        writer.write(_frames()[0])
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_frames_of_another_size_are_refused(tmp_path):
    with pytest.raises(GeoTrackError, match="frame 1 is 32x48 but the video is 64x48"):
        with VideoWriter(tmp_path / "v.mp4", 30.0) as writer:
            writer.write(_frames()[0])
            writer.write(_frames()[0][:, :32])
    assert list(tmp_path.iterdir()) == []


def test_an_image_folder_is_read_in_natural_order(tmp_path):
    frames = _frames(12)
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"frame_{i}.png"), f[:, :, ::-1])
    (tmp_path / "notes.txt").write_text("not a frame")
    source = open_frames(tmp_path)
    assert (source.n_frames, source.width, source.height, source.fps) == (12, 64, 48, None)
    back = list(source)
    assert len(back) == 12
    for a, b in zip(frames, back, strict=True):
        np.testing.assert_array_equal(a, b)  # frame_10 after frame_9, not after frame_1


def test_bad_inputs_are_named(tmp_path):
    with pytest.raises(GeoTrackError, match="no such video file or image folder"):
        open_frames(tmp_path / "missing.mp4")
    with pytest.raises(GeoTrackError, match="holds no images"):
        open_frames(tmp_path)
    bad = tmp_path / "clip.mp4"
    bad.write_text("not a video")
    with pytest.raises(GeoTrackError, match="cannot decode this file as a video"):
        open_frames(bad)
    cv2.imwrite(str(tmp_path / "a.png"), _frames()[0])
    cv2.imwrite(str(tmp_path / "b.png"), _frames()[0][:20])
    with pytest.raises(GeoTrackError, match="b.png: the image is 64x20 but the folder's first"):
        list(open_frames(tmp_path))


def test_overlay_outlines_the_silhouette(arm, arm_camera, arm_clip):
    frames, qpos = arm_clip
    with Overlay(arm, arm_camera, sites=["palm"]) as overlay:
        img = overlay.draw(frames[0], qpos[0], label="0 OK")
        geom, _ = overlay._renderer.geoms_and_depth(qpos[0])
    assert img.shape == frames[0].shape and img.dtype == np.uint8
    green = np.all(img == STATUS_COLORS["OK"], axis=2)
    inside = geom >= 0
    # the outline is on the model (its boundary band and the seams between geoms)
    assert green.sum() > 50 and (green & inside).sum() > 0.8 * green.sum()
    far = cv2.dilate(inside.astype(np.uint8), np.ones((15, 15))) == 0
    np.testing.assert_array_equal(
        img[far & (np.arange(120)[:, None] > 30)], frames[0][far & (np.arange(120)[:, None] > 30)]
    )


def test_error_colors_run_green_to_red():
    c = error_colors([0.0, 30.0, 100.0, np.nan])
    assert (
        tuple(c[0]) == (0, 255, 0) and tuple(c[2]) == (255, 0, 0) and tuple(c[3]) == (128, 128, 128)
    )
    assert c[1, 0] > 200 and c[1, 1] > 200  # yellow in between


def test_overlay_with_truth_and_errors(arm, arm_camera, arm_clip):
    frames, qpos = arm_clip
    with Overlay(arm, arm_camera) as overlay:
        img = overlay.draw(frames[5], ARM_Q0, truth_qpos=qpos[5], body_errors_mm=[5.0, 30.0, 80.0])
    assert np.any(np.all(img == (0, 229, 255), axis=2))  # the truth's cyan skeleton
