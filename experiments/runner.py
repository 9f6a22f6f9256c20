"""Run registered methods on a rendered sequence and score them (no file output here).

:func:`evaluate_sequence` is the library layer under :mod:`experiments.run`: it runs every
method (optionally in parallel processes), shows a tqdm bar per method, and returns the
outputs with their per-frame tables, summary rows and surface tables.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import pickle
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits
from tqdm import tqdm

import geotrack
from experiments import evaluate as E
from experiments.methods import MethodContext, MethodOutput, get_methods

__all__ = ["MethodResult", "evaluate_sequence", "subsample"]


@dataclass(frozen=True)
class MethodResult:
    name: str
    description: str
    output: MethodOutput
    frames: pd.DataFrame  # per-frame metrics
    summary: dict
    surfaces: pd.DataFrame


@dataclass(frozen=True)
class _Job:
    """What a worker process needs: no Sequence object (it may not pickle cheaply)."""

    frames_path: str
    camera: dict
    body_xml: str
    tracked_joints: tuple
    q0: np.ndarray
    constraints: tuple
    prior: tuple
    method: str
    weight_scale: float = 1.0
    options_overrides: dict = field(default_factory=dict)
    position: int = 0
    progress: bool = True


def subsample(seq, stride: int):
    """A view of ``seq`` with every ``stride``-th frame (speed ablation): frames, qpos,
    depth and segmentation strided, fps divided by ``stride``."""
    import dataclasses

    if stride == 1:
        return seq
    changes = {"frames": seq.frames[::stride], "qpos": seq.qpos[::stride], "fps": seq.fps / stride}
    for name in ("depth", "segmentation"):
        if getattr(seq, name, None) is not None:
            changes[name] = getattr(seq, name)[::stride]
    config = dict(getattr(seq, "config", {}) or {})
    config["stride"] = stride
    changes["config"] = config
    return dataclasses.replace(seq, **changes)


def _bar(method: str, total: int, position: int, enabled: bool):
    return tqdm(
        total=total,
        desc=f"{method:>18}",
        position=position,
        leave=True,
        disable=not enabled,
        dynamic_ncols=True,
        unit="frame",
    )


def _run_one(ctx_args: dict, method, total: int, position: int, progress: bool) -> MethodOutput:
    bar = _bar(method.name, total, position, progress)

    def callback(frame_index: int, run: int = 0) -> None:
        bar.n = frame_index + 1
        if run:
            bar.set_postfix_str(f"run {run}", refresh=False)
        bar.refresh()

    try:
        # The solves are tiny (<= 40 unknowns): waking the BLAS thread pool for each one
        # cost ~10 ms a solve on the 2-core machine (experiments/bench.py docstring).
        with threadpool_limits(limits=1, user_api="blas"):
            return method.fn(MethodContext(callback=callback, **ctx_args))
    finally:
        bar.close()


def _worker(job: _Job) -> MethodOutput:
    frames = np.load(job.frames_path, mmap_mode="r")
    model = geotrack.BodyModel.from_xml(job.body_xml, tracked_joints=job.tracked_joints)
    (method,) = get_methods([job.method])
    ctx_args = dict(
        frames=np.asarray(frames),
        camera=geotrack.Camera.from_dict(job.camera),
        model=model,
        q0=job.q0,
        constraints=job.constraints,
        prior=job.prior,
        weight_scale=job.weight_scale,
        options_overrides=job.options_overrides,
    )
    return _run_one(ctx_args, method, len(frames), job.position, job.progress)


def _run_parallel(seq, methods, jobs: int, progress: bool, weight_scale, overrides):
    with tempfile.TemporaryDirectory(prefix="geotrack-frames-") as tmp:
        path = str(Path(tmp) / "frames.npy")
        np.save(path, np.asarray(seq.frames))
        base = dict(
            frames_path=path,
            camera=seq.camera.to_dict(),
            body_xml=seq.body_xml,
            tracked_joints=tuple(seq.tracked_joints),
            q0=np.asarray(seq.qpos[0]),
            constraints=tuple(seq.constraints),
            prior=tuple(seq.prior),
            weight_scale=weight_scale,
            options_overrides=dict(overrides),
            progress=progress,
        )
        pickle.dumps(base["constraints"])  # fail here, clearly, if a locus cannot travel
        ctx = multiprocessing.get_context("spawn")  # no fork of an OpenGL context
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = {
                m.name: pool.submit(_worker, _Job(method=m.name, position=i, **base))
                for i, m in enumerate(methods)
            }
            return {name: f.result() for name, f in futures.items()}


def evaluate_sequence(
    seq,
    *,
    methods=None,
    jobs: int = 1,
    progress: bool = True,
    lost_mm: float = E.LOST_MPJPE_MM,
    weight_scale: float = 1.0,
    options_overrides=None,
    model=None,
) -> dict[str, MethodResult]:
    """Run ``methods`` (names; default all registered) on ``seq`` and score each.

    Parameters
    ----------
    seq : sim_scenes.Sequence
    jobs : int
        Worker processes (1 runs in this process; >1 needs picklable constraints).
    weight_scale : float
        Multiplies every constraint weight (weight ablation).
    options_overrides : dict, optional
        TrackerOptions fields replaced in every geotrack method (component ablation).

    Returns
    -------
    dict of method name to MethodResult, in the order of ``methods``.
    """
    chosen = get_methods(methods)
    model = model or geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    overrides = dict(options_overrides or {})
    if jobs > 1 and len(chosen) > 1:
        outputs = _run_parallel(seq, chosen, jobs, progress, weight_scale, overrides)
    else:
        ctx_args = dict(
            frames=np.asarray(seq.frames),
            camera=seq.camera,
            model=model,
            q0=np.asarray(seq.qpos[0], dtype=float),
            constraints=tuple(seq.constraints),
            prior=tuple(seq.prior),
            weight_scale=weight_scale,
            options_overrides=overrides,
        )
        outputs = {m.name: _run_one(ctx_args, m, len(seq.frames), 0, progress) for m in chosen}
    truth = E.truth_of(seq, model)
    results = {}
    for m in chosen:
        out = outputs[m.name]
        table = E.frame_table(m.name, out, truth, model)
        results[m.name] = MethodResult(
            name=m.name,
            description=m.description,
            output=out,
            frames=table,
            summary=E.summary_row(m.name, m.description, table, truth, out, lost_mm=lost_mm),
            surfaces=E.surface_table(m.name, out, truth),
        )
    return results
