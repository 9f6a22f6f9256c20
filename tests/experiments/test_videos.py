"""experiments.videos: one overlay video per method, one frame per input frame."""

import cv2
import numpy as np

import geotrack
from experiments.videos import write_overlay_videos


def test_one_video_per_method_with_every_frame(sequence, tmp_path):
    model = geotrack.BodyModel.from_xml(sequence.body_xml)
    shifted = sequence.qpos.copy()
    shifted[:, 0] += 0.03
    shifted[2] = np.nan  # a failed frame shows the frame alone
    paths = write_overlay_videos(
        tmp_path, sequence, model, {"truth": sequence.qpos, "shifted": shifted}
    )
    assert [p.name for p in paths] == ["truth.mp4", "shifted.mp4"]
    for p in paths:
        cap = cv2.VideoCapture(str(p))
        n = 0
        while cap.read()[0]:
            n += 1
        assert n == len(sequence.frames)
