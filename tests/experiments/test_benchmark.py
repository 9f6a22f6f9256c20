"""The leaderboard: medians over seeds with a deterministic bootstrap CI (or min–max)."""

import json

import numpy as np
import pandas as pd
import pytest

from experiments import benchmark, executor


def test_fewer_than_five_seeds_give_the_min_max_range():
    r = benchmark.median_interval([3.0, 1.0, 2.0, np.nan])
    assert r == {"median": 2.0, "ci_low": 1.0, "ci_high": 3.0, "n": 3, "interval": "min-max"}


def test_bootstrap_interval_of_the_median_is_deterministic_and_brackets_it():
    values = [10.0, 12.0, 11.0, 30.0, 9.0, 10.5, 13.0, 11.5, 10.2, 12.4]
    a, b = benchmark.median_interval(values), benchmark.median_interval(values)
    assert a == b and a["interval"] == "bootstrap95" and a["n"] == 10
    assert a["median"] == np.median(values)
    assert min(values) <= a["ci_low"] <= a["median"] <= a["ci_high"] <= max(values)
    assert a["ci_high"] < 30.0  # the median's interval ignores the one outlier


def test_constant_values_and_no_values():
    assert benchmark.median_interval([2.0] * 6)["ci_low"] == 2.0
    assert benchmark.median_interval([np.nan, np.inf])["interval"] == "none"


def test_every_numeric_summary_column_is_aggregated_bookkeeping_is_not():
    runs = pd.DataFrame(
        {
            "scene": ["s"] * 4,
            "method": ["a", "a", "b", "b"],
            "seed": [100, 101, 100, 101],
            "mpjpe_mm": [1.0, 3.0, 5.0, 7.0],
            "brand_new_metric_mm": [0.1, 0.3, 0.5, 0.7],
            "lost_frame": [-1, 4, -1, -1],
            "n_frames": [10] * 4,
            "description": ["x"] * 4,
        }
    )
    board = benchmark.leaderboard(runs)
    assert list(board.columns[:7]) == [
        "scene",
        "method",
        "metric",
        "median",
        "ci_low",
        "ci_high",
        "n",
    ]
    assert set(board["metric"]) == {"mpjpe_mm", "brand_new_metric_mm"}
    row = board[(board["method"] == "a") & (board["metric"] == "mpjpe_mm")].iloc[0]
    assert (row["median"], row["ci_low"], row["ci_high"], row["n"]) == (2.0, 1.0, 3.0, 2)
    md = benchmark.leaderboard_markdown(
        board, runs, {"seeds": [100, 101], "workers": 1, "wall_time_s": 1}
    )
    assert "test seeds" in md and "min–max" in md
    assert "| a | 2 [1, 3] | 1/2 |" in md  # mpjpe, then the lost runs
    missing = [m for m in benchmark.HEADLINE if m != "mpjpe_mm"]
    assert f"(skipped): {', '.join(missing)}" in md


def test_benchmark_writes_leaderboard_runs_and_run_json(sequence, oracles, tmp_path, monkeypatch):
    monkeypatch.setattr(executor, "_load", lambda render: sequence)
    board, runs = benchmark.run_benchmark(
        ["synthetic"],
        out=tmp_path,
        seeds=[100, 101, 102, 103, 104],
        methods=oracles,
        progress=False,
        resume=False,
    )
    assert len(runs) == 5 * len(oracles)
    assert list(runs[["scene", "seed", "method"]].iloc[1]) == ["synthetic", 100, "oracle-shift"]
    written = pd.read_csv(tmp_path / "leaderboard.csv")
    shift = written[(written["method"] == "oracle-shift") & (written["metric"] == "mpjpe_mm")]
    assert shift["median"].item() == pytest.approx(10.0)
    assert shift["interval"].item() == "bootstrap95" and shift["n"].item() == 5
    assert "## synthetic" in (tmp_path / "leaderboard.md").read_text()
    assert len(pd.read_csv(tmp_path / "runs.csv")) == 10
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["config"]["seeds"] == [100, 101, 102, 103, 104]
    assert meta["config"]["seed_set"] == "test"
    assert not list(tmp_path.glob(".*"))  # the staging directory is gone
    assert not (tmp_path / "surfaces.csv").exists()  # no method estimated a surface
    det = pd.read_csv(tmp_path / "detector.csv").set_index("run")
    assert list(det.index) == ["synthetic oracle-truth", "synthetic oracle-shift", "all"]
    # the truth's frames are good and OK; 10 mm off is neither good nor bad
    assert det.loc["synthetic oracle-truth", "good"] == 5 * (len(sequence.qpos) - 1)
    assert det.loc["all", "alarms_on_good"] == 0 and det.loc["all", "bad"] == 0
    assert "| synthetic oracle-shift |" in (tmp_path / "detector.md").read_text()


def test_surface_rows_tag_each_estimated_surface_with_its_run():
    from types import SimpleNamespace

    table = pd.DataFrame({"method": ["est", "est"], "site": ["s", "s"], "round": [1, 2]})
    results = [
        SimpleNamespace(summary={"scene": "door", "seed": 100}, surfaces=table),
        SimpleNamespace(summary={"scene": "door", "seed": 100}, surfaces=pd.DataFrame()),
        SimpleNamespace(summary={"scene": "ski", "seed": 101}, surfaces=table.iloc[:1]),
    ]
    rows = benchmark.surface_rows(results)
    assert list(rows.columns[:3]) == ["scene", "seed", "method"]
    assert rows[["scene", "seed", "round"]].values.tolist() == [
        ["door", 100, 1],
        ["door", 100, 2],
        ["ski", 101, 1],
    ]
    assert benchmark.surface_rows(results[1:2]).empty


def test_seed_sets():
    assert benchmark.seed_set(range(100, 110)) == "test"
    assert benchmark.seed_set([0, 3]) == "dev"
    assert benchmark.seed_set([0, 100]) == "custom"
    assert not set(benchmark.DEV_SEEDS) & set(benchmark.TEST_SEEDS)
