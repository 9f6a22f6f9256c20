"""Overlay videos of every method on a scene: the estimated model's outline and skeleton
over the frames, coloured by its error against the ground truth (green <= 10 mm, red
>= 50 mm MPJPE), with the true skeleton in cyan.

One H.264 file per method (``geotrack.video``: mp4v where H.264 is unavailable), e.g.
``results/<scene>/videos/<method>.mp4`` — videos are not committed (``*.mp4`` is
git-ignored).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from geotrack.io import pose_trajectory
from geotrack.video import Overlay, VideoWriter, error_colors

__all__ = ["write_overlay_videos"]


def write_overlay_videos(
    out_dir, seq, model, qpos_by_method: Mapping[str, np.ndarray], *, crf: int = 23
) -> list[Path]:
    """Write ``out_dir/<method>.mp4`` for each method; returns the paths.

    Parameters
    ----------
    out_dir : str or Path
    seq : sim_scenes.Sequence
        Frames, camera, fps, constraints and the true ``qpos``.
    model : geotrack.BodyModel
        The body model the trajectories belong to.
    qpos_by_method : mapping of str -> ndarray of shape (T, nq)
        Each method's trajectory (e.g. ``{name: r.output.qpos}``); NaN frames show the
        frame without a model.
    crf : int
        H.264 quality (23: x264's default; the videos are for looking at).
    """
    out = Path(out_dir)
    sites = list(dict.fromkeys(c.site for c in seq.constraints))
    true_bodies = pose_trajectory(model, seq.qpos)[0]
    paths = []
    with Overlay(model, seq.camera, sites=sites) as overlay:
        for name, qpos in qpos_by_method.items():
            qpos = np.asarray(qpos, dtype=float)
            est_bodies = pose_trajectory(model, qpos)[0]
            err_mm = np.linalg.norm(est_bodies - true_bodies, axis=2) * 1000  # (T, n_bodies)
            with VideoWriter(out / f"{name}.mp4", seq.fps, crf=crf) as writer:
                for t, frame in enumerate(seq.frames):
                    if not np.all(np.isfinite(qpos[t])):
                        writer.write(frame)
                        continue
                    mpjpe = float(np.mean(err_mm[t]))
                    img = overlay.draw(
                        frame,
                        qpos[t],
                        color=tuple(int(c) for c in error_colors([mpjpe])[0]),
                        truth_qpos=seq.qpos[t],
                        body_errors_mm=err_mm[t],
                        label=f"{name}  {t}  MPJPE {mpjpe:.0f} mm",
                    )
                    writer.write(img)
            paths.append(writer.path)
    return paths
