"""Ablation bookkeeping: aggregation over seeds, component switches, the weight sweep."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

import geotrack
from experiments import ablations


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
    assert ablations._seeds(4, 3, 0.0) == [4]
    assert ablations._seeds(4, 3, 2.0) == [4, 5, 6]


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
