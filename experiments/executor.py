"""The one execution path of every experiment: tasks run in this process or on Dask.

A :class:`Track` task is one method on one sequence (a scene render, optionally strided or
re-weighted, with TrackerOptions overrides) scored against the truth; it returns a
:class:`experiments.runner.MethodResult`. :func:`run_tasks` runs a list of them:

- ``workers=1`` and no scheduler: one after the other in this process (per-frame progress
  bars, exceptions as they are);
- ``workers=N > 1``: a ``distributed.LocalCluster`` of N worker processes with one thread
  each, on 127.0.0.1 only (the dashboard on a free port);
- ``scheduler="tcp://HOST:PORT"``: an existing Dask scheduler (``dask scheduler`` and
  ``dask worker`` processes, or dask-jobqueue on a batch system).

On Dask each distinct :class:`Render` is one task that renders the scene into the
content-keyed render cache (``GEOTRACK_CACHE``) — or finds it there — and the track tasks
that need it depend on it and read it from that cache. A worker keeps the last two
sequences it loaded in memory, and tasks run in render order (Dask priorities) so that
consecutive tasks on a worker mostly reuse them. On several machines the cache directory
must be shared (e.g. NFS), otherwise each worker renders a sequence once for itself on
first use.

Resume: with a :class:`Store`, each finished task's result is written (atomically) to a
file named by the SHA-256 of the task and of the source and package versions that produce
the numbers; a rerun after an interrupt or a crash skips those tasks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import logging
import pickle
import signal
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from tqdm import tqdm

from experiments.io import atomic_path
from geotrack.errors import GeoTrackError

__all__ = [
    "Render",
    "Track",
    "Store",
    "run_tasks",
    "client",
    "task_key",
    "code_version",
    "render_scene",
    "scene_names",
]

log = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parent.parent
#: Source that determines a task's numbers (its hash is part of every task key): the
#: tracker, the scenes and their renderer, the method registry and the scoring code.
_NUMERIC_SOURCES = (
    "geotrack",
    "sim_scenes",
    "experiments/methods.py",
    "experiments/evaluate.py",
    "experiments/metrics.py",
    "experiments/runner.py",
    "experiments/executor.py",
)
_NUMERIC_PACKAGES = ("numpy", "scipy", "mujoco", "opencv-python-headless", "pandas")


def _sim_scenes():
    try:
        import sim_scenes
    except ImportError as exc:  # the package is part of this project; say so
        raise GeoTrackError(
            f"cannot import sim_scenes ({exc}); install the project with pip install -e ."
        ) from exc
    return sim_scenes


def scene_names() -> list[str]:
    return list(_sim_scenes().names())


def render_scene(
    scene: str,
    *,
    n_frames=None,
    seed=0,
    width=None,
    height=None,
    noise_sigma=0.0,
    shading=True,
    n_cameras=1,
):
    """``sim_scenes.render`` with the disk cache on (GEOTRACK_CACHE); ``n_cameras`` > 1
    adds the views of cameras 2..N (``seq.views``, ``seq.cameras``)."""
    names = scene_names()
    if scene not in names:
        raise GeoTrackError(f"unknown scene {scene!r}; valid scenes are {', '.join(names)}")
    return _sim_scenes().render(
        scene,
        n_frames=n_frames,
        width=width,
        height=height,
        seed=seed,
        noise_sigma=noise_sigma,
        shading=shading,
        cache=True,
        n_cameras=n_cameras,
    )


@dataclass(frozen=True)
class Render:
    """A scene render: the arguments of :func:`render_scene`."""

    scene: str
    seed: int = 0
    n_frames: int | None = None
    width: int | None = None
    height: int | None = None
    noise_sigma: float = 0.0
    shading: bool = True
    n_cameras: int = 1

    def identity(self) -> dict:
        """The render's settings (JSON-ready); ``n_cameras`` only when above 1, so that a
        one-camera render keeps the task and render keys it had before the field existed."""
        d = dataclasses.asdict(self)
        if d["n_cameras"] == 1:
            del d["n_cameras"]
        return d

    def load(self):
        """The rendered sequence (from the render cache), without depth and segmentation."""
        return _load(self)


@functools.lru_cache(maxsize=2)  # a worker alternates between two renders at most
def _load(render: Render):
    seq = render_scene(**dataclasses.asdict(render))
    # methods and scoring read neither; at 1280x960 they are 1 GB of a worker's memory
    return dataclasses.replace(seq, depth=None, segmentation=None)


@dataclass(frozen=True)
class Track:
    """One method run on one sequence and scored.

    Attributes
    ----------
    render : Render or None
        The scene render; None when the sequence is passed to :func:`run_tasks` in memory.
    method : str
        A registered method id.
    stride : int
        Every ``stride``-th frame of the render (video speed, ``runner.subsample``).
    weight : float, optional
        Sets every constraint weight to this value (weight ablation).
    weight_scale : float
        Multiplies every constraint weight.
    options_overrides : dict
        TrackerOptions fields replaced in the method (component ablation, tracker variants).
    lost_mm : float, optional
        Lost-track threshold on MPJPE (default ``evaluate.LOST_MPJPE_MM``).
    tags : dict
        Columns added to the summary row and the per-frame table (scene, seed, cell, ...);
        not part of the task's identity.
    """

    render: Render | None
    method: str
    stride: int = 1
    weight: float | None = None
    weight_scale: float = 1.0
    options_overrides: dict = field(default_factory=dict)
    lost_mm: float | None = None
    tags: dict = field(default_factory=dict)

    def identity(self) -> dict:
        """What determines the task's numbers (JSON-ready)."""
        d = dataclasses.asdict(self)
        d.pop("tags")
        d["render"] = None if self.render is None else self.render.identity()
        return d


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 (16 hex digits) of the sources and package versions a task's numbers depend on."""
    h = hashlib.sha256()
    for entry in _NUMERIC_SOURCES:
        path = _ROOT / entry
        files = sorted(path.rglob("*")) if path.is_dir() else [path]
        for f in files:
            if f.is_file() and f.suffix in (".py", ".xml"):
                h.update(str(f.relative_to(_ROOT)).encode())
                h.update(f.read_bytes())
    for pkg in _NUMERIC_PACKAGES:
        with contextlib.suppress(metadata.PackageNotFoundError):
            h.update(f"{pkg}=={metadata.version(pkg)}".encode())
    return h.hexdigest()[:16]


def task_key(task: Track) -> str:
    """Content key of a task: its identity and :func:`code_version`."""
    payload = json.dumps({"task": task.identity(), "code": code_version()}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def _run(task: Track, seq=None, progress: bool = False):
    """Run one task in this process (``seq``: the in-memory sequence, if not rendered)."""
    from experiments.runner import reweighted, run_method, subsample  # (runner imports us)

    if seq is None:
        if task.render is None:
            raise GeoTrackError(f"task {task.method!r} has neither a render nor a sequence")
        seq = task.render.load()
    seq = subsample(seq, task.stride)
    if task.weight is not None:
        seq = reweighted(seq, task.weight)
    kwargs = {} if task.lost_mm is None else {"lost_mm": task.lost_mm}
    result = run_method(
        seq,
        task.method,
        weight_scale=task.weight_scale,
        options_overrides=task.options_overrides,
        progress=progress,
        **kwargs,
    )
    tags = dict(task.tags)
    frames = result.frames
    for i, (k, v) in enumerate(tags.items()):
        frames.insert(i, k, v)
    return dataclasses.replace(result, summary={**tags, **result.summary}, frames=frames)


def _ensure_rendered(render: Render) -> str:
    """Dask task: render into the cache (or find it there); keeps it in this worker.

    The renderer's progress bar is not shown: bars of several workers would interleave
    with the bar over finished tasks."""
    with contextlib.redirect_stderr(io.StringIO()):
        seq = render.load()
    return f"{render.scene} seed {render.seed}: {seq.frames.shape}"


def _run_after(_rendered: str, task: Track):
    """Dask task: ``_run(task)`` once its render task has finished."""
    return _run(task)


class Store:
    """Finished task results on disk, one pickle per task key (resume after an interrupt).

    A file that cannot be read is treated as missing (the task runs again).
    """

    def __init__(self, root):
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / f"{key}.pkl"

    def get(self, key: str):
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            with open(path, "rb") as f:
                return pickle.load(f)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError) as err:
            log.warning("running again: stored result %s is unreadable (%s)", path, err)
            return None

    def put(self, key: str, value) -> None:
        with atomic_path(self.path(key)) as tmp, open(tmp, "wb") as f:
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)


def default_store() -> Store:
    """The store under ``$GEOTRACK_CACHE/runs`` (beside the render cache)."""
    from sim_scenes._cache import cache_dir

    return Store(cache_dir() / "runs")


@contextlib.contextmanager
def client(workers: int = 1, scheduler: str | None = None, timeout_s: float = 20.0) -> Iterator:
    """A ``distributed.Client``: on ``scheduler`` (connecting for at most ``timeout_s``), or
    on a new loopback LocalCluster of ``workers`` processes."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise GeoTrackError(
            f"cannot import dask.distributed ({exc}); install the project with pip install -e ."
        ) from exc
    # the cluster's own log lines (worker start/stop, closing comms) are not for the user
    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise GeoTrackError(
                f"cannot connect to the Dask scheduler at {scheduler!r} ({exc}); start one "
                "with 'dask scheduler --host HOST --port PORT' and give --scheduler tcp://HOST:PORT"
            ) from exc
        with c:
            yield c
        return
    with _workers_ignore_sigint():
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # a free port: None does not switch the dashboard off in distributed, and
            # 8787 may belong to another cluster on the machine
            dashboard_address=":0",
            silence_logs=logging.CRITICAL,  # task errors reach us through the futures
        )
    with cluster, Client(cluster) as c:
        yield c


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Start worker processes with SIGINT ignored (inherited through spawn): Ctrl-C in a
    terminal reaches the whole process group, and only this process should handle it —
    by cancelling the tasks and closing the cluster — not every worker with a traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _bar(total: int, desc: str, progress: bool):
    return tqdm(total=total, desc=desc, unit="run", disable=not progress, dynamic_ncols=True)


def run_tasks(
    tasks: Sequence[Track],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    seq=None,
    resume: bool = False,
    store: Store | None = None,
    progress: bool = True,
    desc: str = "runs",
) -> list:
    """Run ``tasks``; returns their MethodResults in the order of ``tasks``.

    Parameters
    ----------
    tasks : sequence of Track
    workers : int
        1: in this process; N > 1: a LocalCluster of N single-threaded worker processes.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``); overrides ``workers``.
    seq : sim_scenes.Sequence, optional
        The sequence of the tasks whose ``render`` is None (sent to the workers once).
    resume : bool
        Read finished results from, and write new ones to, ``store`` (default
        :func:`default_store`); the tasks found there are not run again.
    store : Store, optional
        Where results are kept with ``resume`` (default ``$GEOTRACK_CACHE/runs``).
    progress : bool
        A tqdm bar over finished tasks (and, in this process, one over frames).
    """
    tasks = list(tasks)
    keys = [task_key(t) for t in tasks]
    store = (store or default_store()) if resume else None
    # only rendered tasks are stored: an in-memory sequence is not part of the key
    if store is not None and any(t.render is None for t in tasks):
        store = None
    results: list = [None] * len(tasks)
    if store is not None:
        for i, k in enumerate(keys):
            results[i] = store.get(k)
    todo = [i for i, r in enumerate(results) if r is None]
    bar = _bar(len(tasks), desc, progress)
    bar.update(len(tasks) - len(todo))
    try:
        if not todo:
            return results
        if workers == 1 and scheduler is None:
            for i in todo:
                results[i] = _run(tasks[i], seq if tasks[i].render is None else None, progress)
                if store is not None:
                    store.put(keys[i], results[i])
                bar.update(1)
            return results
        _run_distributed(tasks, todo, keys, results, workers, scheduler, seq, store, bar)
        return results
    finally:
        bar.close()


def _render_key(render: Render) -> str:
    payload = json.dumps(render.identity(), sort_keys=True)
    return "render-" + hashlib.sha256(payload.encode()).hexdigest()[:16]


def _run_distributed(tasks, todo, keys, results, workers, scheduler, seq, store, bar) -> None:
    from distributed import as_completed

    # group by render (first appearance order), so a worker mostly reuses its loaded one
    first: dict = {}
    for i in todo:
        first.setdefault(tasks[i].render, i)
    order = sorted(todo, key=lambda i: (first[tasks[i].render], i))
    with client(workers, scheduler) as c:
        data = None
        if any(tasks[i].render is None for i in order):
            if seq is None:
                raise GeoTrackError("run_tasks: tasks without a render need seq=")
            data = c.scatter(dataclasses.replace(seq, depth=None, segmentation=None))
        renders = {}
        futures = {}
        # explicit priorities (higher runs first): tasks in this order, each render just
        # before its first track, so the workers go through the renders one by one
        for rank, i in enumerate(order):
            t, priority = tasks[i], -2 * rank
            if t.render is None:
                fut = c.submit(_run, t, data, key=f"track-{i}-{keys[i]}", priority=priority)
            else:
                if t.render not in renders:
                    renders[t.render] = c.submit(
                        _ensure_rendered, t.render, key=_render_key(t.render), priority=priority + 1
                    )
                fut = c.submit(
                    _run_after, renders[t.render], t, key=f"track-{i}-{keys[i]}", priority=priority
                )
            futures[fut] = i
        try:
            for fut in as_completed(list(futures)):
                i = futures[fut]
                results[i] = fut.result()  # a task's exception is raised here
                if store is not None:
                    store.put(keys[i], results[i])
                bar.update(1)
        except BaseException:
            c.cancel(list(futures) + list(renders.values()), force=True)
            raise
