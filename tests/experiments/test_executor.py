"""The Dask execution path gives the numbers of the in-process one; finished tasks resume.

The cluster tests render a tiny ski clip (8 frames, 160x120, dev seeds 0 and 1) and run
two real methods: on a LocalCluster of 2 worker processes, and on a scheduler and two
workers started from the command line (``dask scheduler`` / ``dask worker``) on 127.0.0.1.
"""

import contextlib
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from experiments import benchmark, executor
from experiments.executor import Render, Store, Track, run_tasks, task_key

TINY = dict(n_frames=8, width=160, height=120)
SEEDS = [0, 1]
METHODS = ["gradient", "constrained"]


def _numbers(runs: pd.DataFrame) -> pd.DataFrame:
    """Everything but the timing columns (the only ones allowed to differ)."""
    return runs[[c for c in runs if not c.startswith("time_")]].reset_index(drop=True)


def _bench(tmp: Path, name: str, **execution) -> pd.DataFrame:
    _, runs = benchmark.run_benchmark(
        ["ski"],
        out=tmp / name,
        seeds=SEEDS,
        methods=METHODS,
        progress=False,
        resume=False,
        **TINY,
        **execution,
    )
    return runs


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    return _bench(tmp_path_factory.mktemp("bench"), "workers1", workers=1)


@pytest.mark.slow
def test_local_cluster_of_two_workers_gives_the_in_process_numbers(in_process, tmp_path):
    runs = _bench(tmp_path, "workers2", workers=2)
    assert len(runs) == len(SEEDS) * len(METHODS)
    # the clip is not trivial: the tracker moved (errors far above round-off)
    assert (runs["mpjpe_mm"] > 1.0).all()
    pd.testing.assert_frame_equal(_numbers(runs), _numbers(in_process), check_exact=True)


@contextlib.contextmanager
def _command_line_cluster(tmp: Path, n_workers: int = 2):
    dask = str(Path(sys.executable).parent / "dask")
    info = tmp / "scheduler.json"
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
            + ["--scheduler-file", str(info)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        for i in range(n_workers):
            procs.append(
                subprocess.Popen(
                    [dask, "worker", "--scheduler-file", str(info), "--host", "127.0.0.1"]
                    + ["--nthreads", "1", "--no-dashboard", "--name", f"w{i}"],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from distributed import Client

        with Client(scheduler_file=str(info), timeout="30s") as c:
            c.wait_for_workers(n_workers, timeout=120)
            yield c.scheduler.address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_scheduler_started_from_the_command_line_gives_the_in_process_numbers(in_process, tmp_path):
    with _command_line_cluster(tmp_path) as address:
        assert address.startswith("tcp://127.0.0.1:")
        runs = _bench(tmp_path, "scheduler", scheduler=address)
    pd.testing.assert_frame_equal(_numbers(runs), _numbers(in_process), check_exact=True)


@pytest.mark.slow
def test_run_scene_with_two_jobs_gives_the_in_process_numbers():
    from experiments.run import run_scene

    one = run_scene("ski", seed=0, methods=METHODS, jobs=1, progress=False, **TINY)
    two = run_scene("ski", seed=0, methods=METHODS, jobs=2, progress=False, **TINY)
    assert list(two.methods) == METHODS
    pd.testing.assert_frame_equal(_numbers(two.summary), _numbers(one.summary), check_exact=True)
    pd.testing.assert_frame_equal(
        two.metrics.drop(columns="time_ms"), one.metrics.drop(columns="time_ms"), check_exact=True
    )


def test_finished_tasks_are_read_back_instead_of_run(sequence, oracles, tmp_path, monkeypatch):
    from experiments import methods as registry

    calls = []
    truth = registry.METHODS["oracle-truth"].fn

    def counted(ctx):
        calls.append(1)
        return truth(ctx)

    monkeypatch.setattr(executor, "_load", lambda render: sequence)
    monkeypatch.setitem(
        registry.METHODS, "oracle-truth", registry.Method("oracle-truth", "test only", counted)
    )
    store = Store(tmp_path / "runs")
    tasks = [Track(Render("synthetic", s), "oracle-truth", tags={"seed": s}) for s in (0, 1)]
    first = run_tasks(tasks, resume=True, store=store, progress=False)
    assert len(calls) == 2 and len(list(store.root.glob("*.pkl"))) == 2
    again = run_tasks(tasks, resume=True, store=store, progress=False)
    assert len(calls) == 2  # nothing ran twice
    # NaN-aware: metrics undefined on this clip (e.g. root columns) are NaN in both
    pd.testing.assert_frame_equal(
        pd.DataFrame([r.summary for r in again]), pd.DataFrame([r.summary for r in first])
    )
    assert [r.summary["seed"] for r in again] == [0, 1]
    # a corrupt entry is run again, not trusted
    store.path(task_key(tasks[0])).write_bytes(b"not a pickle")
    run_tasks(tasks, resume=True, store=store, progress=False)
    assert len(calls) == 3
    assert not list(store.root.glob(".*"))  # no temporary files left


def test_task_key_follows_what_makes_the_numbers_not_the_tags():
    a = Track(Render("ski", 0, n_frames=10), "constrained", tags={"cell": "x"})
    assert task_key(a) == task_key(Track(Render("ski", 0, n_frames=10), "constrained"))
    for other in (
        Track(Render("ski", 1, n_frames=10), "constrained"),
        Track(Render("ski", 0, n_frames=10), "gradient"),
        Track(Render("ski", 0, n_frames=10), "constrained", stride=2),
        Track(Render("ski", 0, n_frames=10), "constrained", options_overrides={"robust": False}),
        Track(Render("ski", 0, n_frames=10, noise_sigma=5.0), "constrained"),
    ):
        assert task_key(other) != task_key(a)


def test_unreachable_scheduler_is_a_clear_error():
    from geotrack.errors import GeoTrackError

    with pytest.raises(GeoTrackError, match="cannot connect to the Dask scheduler"):
        with executor.client(scheduler="tcp://127.0.0.1:9", timeout_s=1.0):
            pass
