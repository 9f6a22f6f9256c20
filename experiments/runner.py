"""Run registered methods on a rendered sequence and score them (no file output here).

:func:`evaluate_sequence` is the library layer under :mod:`experiments.run`: it runs every
method — in this process, or with ``jobs > 1`` as tasks on a Dask LocalCluster
(:mod:`experiments.executor`, the one parallel path) — shows a tqdm bar per method (or per
finished task), and returns the outputs with their per-frame tables, summary rows and
surface tables.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits
from tqdm import tqdm

import geotrack
from experiments import evaluate as E
from experiments.executor import Track, run_tasks
from experiments.methods import MethodContext, MethodOutput, get_methods

__all__ = ["MethodResult", "evaluate_sequence", "run_method", "subsample", "reweighted"]


@dataclass(frozen=True)
class MethodResult:
    name: str
    description: str
    output: MethodOutput
    frames: pd.DataFrame  # per-frame metrics
    summary: dict
    surfaces: pd.DataFrame


def subsample(seq, stride: int):
    """A view of ``seq`` with every ``stride``-th frame (speed ablation): frames (of every
    camera), qpos, depth and segmentation strided, fps divided by ``stride``."""
    if stride == 1:
        return seq
    changes = {"frames": seq.frames[::stride], "qpos": seq.qpos[::stride], "fps": seq.fps / stride}
    changes["extra_views"] = tuple(v[::stride] for v in seq.extra_views)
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


def reweighted(seq, weight: float):
    """``seq`` with every constraint weight set to ``weight`` (weight ablation)."""
    return dataclasses.replace(
        seq,
        constraints=tuple(dataclasses.replace(c, weight=weight) for c in seq.constraints),
    )


def _context_args(seq, model, weight_scale: float, overrides: dict) -> dict:
    """What a method gets from ``seq``; a render of several cameras gives all its views
    (tuples of clips and cameras, MethodContext), one camera the clip and Camera."""
    several = len(seq.cameras) > 1
    return dict(
        frames=tuple(np.asarray(v) for v in seq.views) if several else np.asarray(seq.frames),
        camera=tuple(seq.cameras) if several else seq.camera,
        model=model,
        q0=np.asarray(seq.qpos[0], dtype=float),
        constraints=tuple(seq.constraints),
        prior=tuple(seq.prior),
        weight_scale=weight_scale,
        options_overrides=dict(overrides),
        fps=float(seq.fps),
    )


def _score(method, out: MethodOutput, truth, model, lost_mm: float) -> MethodResult:
    table = E.frame_table(method.name, out, truth, model)
    return MethodResult(
        name=method.name,
        description=method.description,
        output=out,
        frames=table,
        summary=E.summary_row(method.name, method.description, table, truth, out, lost_mm=lost_mm),
        surfaces=E.surface_table(method.name, out, truth),
    )


def run_method(
    seq,
    method: str,
    *,
    progress: bool = True,
    lost_mm: float = E.LOST_MPJPE_MM,
    weight_scale: float = 1.0,
    options_overrides=None,
    model=None,
    truth=None,
    position: int = 0,
) -> MethodResult:
    """Run one registered method on ``seq`` (with every camera it has) in this process and
    score it (on the first camera where a camera is needed)."""
    (m,) = get_methods([method], n_cameras=len(seq.cameras))
    model = model or geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    ctx_args = _context_args(seq, model, weight_scale, dict(options_overrides or {}))
    out = _run_one(ctx_args, m, len(seq.frames), position, progress)
    return _score(m, out, E.truth_of(seq, model) if truth is None else truth, model, lost_mm)


def evaluate_sequence(
    seq,
    *,
    methods=None,
    jobs: int = 1,
    scheduler: str | None = None,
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
        With several cameras (``seq.cameras``) the methods track all views; the default
        methods are then those with ``Method.views``, and naming another is an error.
    jobs : int
        1 runs in this process; N > 1 on a LocalCluster of N worker processes
        (:func:`experiments.executor.run_tasks`; constraints must pickle).
    scheduler : str, optional
        Address of a running Dask scheduler to run the methods on instead.
    weight_scale : float
        Multiplies every constraint weight (weight ablation).
    options_overrides : dict, optional
        TrackerOptions fields replaced in every geotrack method (component ablation).

    Returns
    -------
    dict of method name to MethodResult, in the order of ``methods``.
    """
    chosen = get_methods(methods, n_cameras=len(seq.cameras))
    overrides = dict(options_overrides or {})
    if (jobs > 1 or scheduler is not None) and len(chosen) > 1:
        tasks = [
            Track(
                None,
                m.name,
                weight_scale=weight_scale,
                options_overrides=overrides,
                lost_mm=lost_mm,
            )
            for m in chosen
        ]
        done = run_tasks(
            tasks, workers=jobs, scheduler=scheduler, seq=seq, progress=progress, desc="methods"
        )
        return {r.name: r for r in done}
    model = model or geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    truth = E.truth_of(seq, model)
    return {
        m.name: run_method(
            seq,
            m.name,
            progress=progress,
            lost_mm=lost_mm,
            weight_scale=weight_scale,
            options_overrides=overrides,
            model=model,
            truth=truth,
            position=i,
        )
        for i, m in enumerate(chosen)
    }
