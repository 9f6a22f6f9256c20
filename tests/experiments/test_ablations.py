"""Ablation bookkeeping: aggregation over seeds, component switches, the weight sweep."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

import geotrack
from experiments import ablations, executor
from experiments.run import run_metadata


def test_aggregate_reports_median_and_min_max_over_seeds():
    runs = pd.DataFrame(
        {
            "noise_sigma": [2.0, 2.0, 2.0, 0.0],
            "method": ["gradient"] * 4,
            "seed": [0, 1, 2, 0],
            "mpjpe_mm": [10.0, 30.0, 20.0, 5.0],
        }
    )
    agg = ablations.aggregate(runs, ["noise_sigma", "method"])
    row = agg[agg["noise_sigma"] == 2.0].iloc[0]
    assert (row["mpjpe_mm"], row["mpjpe_mm_min"], row["mpjpe_mm_max"]) == (20.0, 10.0, 30.0)
    assert row["n_seeds"] == 3
    assert agg[agg["noise_sigma"] == 0.0].iloc[0]["n_seeds"] == 1


def test_noise_free_settings_run_one_seed_noisy_ones_several():
    assert ablations._seeds(4, None, 0.0) == [4]
    assert ablations._seeds(4, None, 2.0) == [4, 5, 6]
    assert ablations._seeds(4, [7, 9], 2.0) == [7, 9]
    assert ablations._seeds(4, [7, 9], 0.0) == [7]


def test_weight_sweep_spans_1e_minus_2_to_1e4_in_log_steps():
    w = np.array(ablations.WEIGHTS)
    assert w[0] == pytest.approx(1e-2) and w[-1] == pytest.approx(1e4)
    np.testing.assert_allclose(np.diff(np.log10(w)), 0.5)


def test_component_switches_are_real_tracker_options_that_differ_from_default():
    default = geotrack.TrackerOptions()
    overrides = ablations.component_overrides(default)
    assert set(overrides) == {"iterations", "pyramid", "reference", "robust loss"}
    for name, override in overrides.items():
        changed = dataclasses.replace(default, **override)
        assert changed != default, name


def test_component_switch_with_a_missing_field_is_a_clear_error():
    @dataclasses.dataclass(frozen=True)
    class Other:
        iterations: int = 5

    with pytest.raises(geotrack.GeoTrackError, match="no field"):
        ablations.component_overrides(Other())


@pytest.mark.parametrize("kind", ["weights", "noise", "shading"])
def test_ablation_writes_csv_and_figure(kind, sequence, oracles, tmp_path, monkeypatch):
    monkeypatch.setattr(executor, "_load", lambda render: sequence)
    path = ablations.run_ablation(
        kind,
        "synthetic",
        out=tmp_path,
        methods=oracles,
        progress=False,
        resume=False,
        metadata=run_metadata,
    )
    agg = pd.read_csv(path)
    record = json.loads((tmp_path / f"{kind}_synthetic_run.json").read_text())
    assert record["config"]["kind"] == kind and record["methods"] == list(oracles)
    assert record["git"]["commit"] and record["versions"]["numpy"]
    param = {"weights": "weight", "noise": "noise_sigma", "shading": "shading"}[kind]
    n_values = {
        "weights": len(ablations.WEIGHTS),
        "noise": len(ablations.NOISE_SIGMAS),
        "shading": 2,
    }[kind]
    assert len(agg) == n_values * len(oracles)
    assert {param, "method", "mpjpe_mm", "mpjpe_mm_min", "mpjpe_mm_max", "n_seeds"} <= set(agg)
    # the oracles ignore the setting: exact is 0 mm, shifted 10 mm, at every value
    exact = agg[agg["method"] == "oracle-truth"]["mpjpe_mm"]
    shifted = agg[agg["method"] == "oracle-shift"]["mpjpe_mm"]
    np.testing.assert_allclose(exact, 0.0, atol=1e-9)
    np.testing.assert_allclose(shifted, 10.0)
    if kind == "noise":  # noisy settings ran three seeds, the noise-free one a single seed
        assert sorted(set(agg["n_seeds"])) == [1, 3]
    assert (tmp_path / f"{kind}_synthetic.png").stat().st_size > 1000
    assert (tmp_path / f"{kind}_synthetic_runs.csv").is_file()


def test_subsample_strides_frames_truth_and_fps(sequence):
    from experiments.runner import subsample

    sub = subsample(sequence, 2)
    assert len(sub.frames) == 3 and sub.fps == sequence.fps / 2
    np.testing.assert_array_equal(sub.qpos, sequence.qpos[::2])
    assert sub.config["stride"] == 2
    assert subsample(sequence, 1) is sequence


def test_rounds_ablation_tables_and_plots_the_surface_per_round(sequence, tmp_path, monkeypatch):
    from experiments import methods as registry
    from geotrack import Curve, Cylinder, Plane

    def estimating(ctx):
        n = len(ctx.frames)
        rounds = tuple(
            {
                "site": "grip_r",
                "round": k,
                "distance_m": 0.001 / k,
                "max_distance_m": 0.002,
                "best": k == 3,
                "status": "CONVERGED",
                "surface": Curve(
                    Cylinder([0.0, 0.5 + 0.01 / k, 0.0], [0.0, 0.0, 1.0], 0.7),
                    Plane([0.0, 0.0, 1.0], 1.0),
                ),
            }
            for k in (1, 2, 3)
        )
        return registry.MethodOutput(
            sequence.qpos.copy(), np.zeros(n), ("",) * n, np.zeros(n, int), rounds
        )

    monkeypatch.setattr(executor, "_load", lambda render: sequence)
    registry.register(registry.Method("oracle-rounds", "test only", estimating))
    try:
        path = ablations.run_ablation(
            "rounds",
            "synthetic",
            out=tmp_path,
            methods=["oracle-rounds"],
            progress=False,
            resume=False,
        )
    finally:
        del registry.METHODS["oracle-rounds"]
    table = pd.read_csv(path)
    assert list(table["round"]) == [1, 2, 3]
    np.testing.assert_allclose(table["a_axis_offset_mm"], [10.0, 5.0, 10.0 / 3], rtol=1e-5)  # %.6g
    assert (tmp_path / "rounds_synthetic.png").stat().st_size > 1000
