"""The robustness matrix: cells, tracker variants, per-cell tables, the loss detector."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

import geotrack
from experiments import executor, robustness
from experiments.run import run_metadata
from geotrack.errors import GeoTrackError


def test_the_matrix_has_24_cells_with_the_specified_settings():
    cells = robustness.cells()
    assert len(cells) == 24 and len({c.name for c in cells}) == 24
    assert {(c.width, c.height) for c in cells} == {(320, 240), (640, 480), (1280, 960)}
    assert {c.shading for c in cells} == {True, False}
    assert {c.stride for c in cells} == {1, 2}
    assert {c.noise_sigma for c in cells} == {0.0, 5.0}
    assert robustness.SEEDS == (0, 1, 2, 3, 4)
    assert robustness.METHODS == ("gradient", "constrained")


def test_cells_are_chosen_by_shell_patterns():
    chosen = robustness.cells(["640x480_*"])
    assert len(chosen) == 8 and all(c.width == 640 for c in chosen)
    assert [c.name for c in robustness.cells(["320x240_albedo_2x_noise5"])] == [
        "320x240_albedo_2x_noise5"
    ]
    with pytest.raises(GeoTrackError, match="match no cell"):
        robustness.cells(["640x480_*", "800x600_*"])


def test_variants_are_the_default_the_legacy_default_and_legacy_without_reference():
    v = robustness.VARIANTS
    assert list(v) == ["default", "old-default", "reference-off"]
    assert v["default"] == {}
    base = geotrack.TrackerOptions()
    old = dataclasses.replace(base, **v["old-default"])
    assert old == geotrack.TrackerOptions.legacy()
    off = dataclasses.replace(base, **v["reference-off"])
    assert not off.reference and not off.template_refresh


def test_one_task_per_cell_seed_method_variant_sharing_the_render_across_speeds():
    cells = robustness.cells(["640x480_shaded_*_noise0"])  # strides 1 and 2
    tasks = robustness.tasks(
        "door",
        seeds=[0, 1],
        cell_list=cells,
        methods=robustness.METHODS,
        variants=robustness.VARIANTS,
    )
    assert len(tasks) == 2 * 2 * 2 * 3
    assert len({t.render for t in tasks}) == 2  # one render per seed for both speeds
    assert {t.stride for t in tasks} == {1, 2}
    assert {t.tags["variant"] for t in tasks} == set(robustness.VARIANTS)


def _frames(site, mpjpe, status, variant="default"):
    n = len(site)
    return pd.DataFrame(
        {
            "variant": variant,
            "frame": np.arange(1, n + 1),
            "status": status,
            "site_err_mm": site,
            "mpjpe_mm": mpjpe,
        }
    )


def test_detector_counts_alarms_on_bad_and_on_good_frames():
    # bad: site > 20 or MPJPE > 50 or no pose; good: site < 5 and MPJPE < 50
    frames = pd.concat(
        [
            _frames(
                site=[30.0, 30.0, 1.0, np.nan, 1.0, 2.0, 3.0, 10.0],
                mpjpe=[1.0, 1.0, 60.0, np.nan, 1.0, 1.0, 1.0, 1.0],
                status=["LOST", "OK", "DEGRADED", "LOST", "OK", "OK", "DEGRADED", "LOST"],
            ),
            _frames([1.0, 1.0], [1.0, 1.0], ["OK", "OK"], variant="other"),
        ]
    )
    table = robustness.detector_table(frames).set_index("variant")
    d = table.loc["default"]
    assert (d["bad"], d["good"], d["alarms_on_bad"], d["alarms_on_good"]) == (4, 3, 3, 1)
    assert d["recall"] == pytest.approx(0.75) and d["false_alarm_rate"] == pytest.approx(1 / 3)
    assert not d["recall_met"] and not d["false_alarm_met"]
    assert table.loc["other", "false_alarm_rate"] == 0.0 and table.loc["other", "bad"] == 0
    assert table.loc["all", "good"] == 5 and table.loc["all", "frames"] == 10
    md = robustness.detector_markdown(table.reset_index())
    assert "| default | 8 | 4 | 3 | 75.0 % (3/4) | 33.3 % (1/3) |" in md


def test_detector_groups_split_the_default_by_scene_method_and_resolution():
    def run(scene, method, width, site, status, variant="default"):
        f = _frames(site, [1.0] * len(site), status, variant=variant)
        return f.assign(scene=scene, method=method, width=width, height=width * 3 // 4)

    frames = pd.concat(
        [
            run("ski", "gradient", 640, [30.0, 1.0], ["DEGRADED", "DEGRADED"]),
            run("door", "gradient", 640, [1.0, 1.0], ["OK", "OK"]),
            run("door", "gradient", 320, [30.0, 30.0], ["LOST", "OK"]),
        ]
    )
    table = robustness.detector_groups(frames)
    assert list(table["group"]) == [
        "door gradient 320x240",
        "door gradient 640x480",
        "ski gradient 640x480",
        "all",
    ]
    t = table.set_index("group")
    assert t.loc["door gradient 320x240", "recall"] == 0.5
    assert t.loc["ski gradient 640x480", "false_alarm_rate"] == 1.0
    assert (t.loc["all", "frames"], t.loc["all", "bad"], t.loc["all", "good"]) == (6, 3, 3)
    other = run("door", "gradient", 320, [1.0], ["DEGRADED"], variant="other")
    both = robustness.detector_groups(pd.concat([frames, other])).set_index("group")
    assert both.loc["other: door gradient 320x240", "false_alarm_rate"] == 1.0
    assert both.loc["default: door gradient 320x240", "recall"] == 0.5


def test_frame_zero_is_not_scored():
    frames = _frames([30.0, 1.0], [1.0, 1.0], ["OK", "OK"])
    frames["frame"] = [0, 1]
    assert robustness.detector_table(frames).iloc[0]["bad"] == 0


def test_matrix_subset_writes_tables_heatmap_frames_and_detector(
    sequence, oracles, tmp_path, monkeypatch
):
    monkeypatch.setattr(executor, "_load", lambda render: sequence)
    variants = {"a": {}, "b": {"robust": False}}
    paths = robustness.run_robustness(
        ["synthetic"],
        out=tmp_path,
        seeds=[0, 1],
        cells_patterns=["320x240_shaded_1x_*"],  # the oracles ignore the stride
        methods=oracles,
        variants=variants,
        progress=False,
        resume=False,
        metadata=run_metadata,
    )
    agg = pd.read_csv(paths[0])
    assert len(agg) == 2 * len(variants) * len(oracles)  # 2 cells (noise levels)
    record = json.loads((tmp_path / "robustness_synthetic_run.json").read_text())
    assert record["config"]["seeds"] == [0, 1] and record["config"]["variants"] == variants
    assert len(record["config"]["cells"]) == 2 and record["git"]["commit"]
    assert record["machine"]["cpu_count"] and record["wall_time_s"] > 0
    for m in robustness.METRICS:
        assert {m, f"{m}_min", f"{m}_max"} <= set(agg)
    assert set(agg["n_seeds"]) == {2} and set(agg["lost_runs"]) == {0}
    shifted = agg[agg["method"] == "oracle-shift"]
    np.testing.assert_allclose(shifted["mpjpe_mm"], 10.0)
    runs = pd.read_csv(tmp_path / "robustness_synthetic_runs.csv")
    assert len(runs) == 2 * 2 * len(variants) * len(oracles)
    frames = pd.read_csv(tmp_path / "robustness_synthetic_frames.csv.gz")
    assert {"cell", "seed", "variant", "method", "frame", "status", "site_err_mm"} <= set(frames)
    assert len(frames) == len(runs) * 6 and set(frames["noise_sigma"]) == {0.0, 5.0}
    det = pd.read_csv(tmp_path / "robustness_synthetic_detector.csv")
    assert list(det["variant"]) == ["a", "b", "all"]
    # oracle-shift: 10 mm site error is neither bad nor good; oracle-truth frames are good
    assert det["bad"].sum() == 0 and det.iloc[-1]["alarms_on_good"] == 0
    assert "| all |" in (tmp_path / "robustness_synthetic_detector.md").read_text()
    groups = pd.read_csv(tmp_path / "robustness_synthetic_detector_groups.csv")
    names = [f"{v}: synthetic {m} 320x240" for v in variants for m in sorted(oracles)]
    assert list(groups["group"]) == [*names, "all"]
    assert groups.iloc[-1]["frames"] == len(runs) * 5  # frame 0 is not scored
    assert (tmp_path / "robustness_synthetic.png").stat().st_size > 1000
    assert not list(tmp_path.glob(".*"))


def test_criterion_table_compares_the_default_with_the_best_other_variant():
    import pandas as pd

    from experiments.robustness import criterion_table

    agg = pd.DataFrame(
        [
            dict(cell="a", method="constrained", variant="default", site_err_mm=1.4, lost_runs=0),
            dict(cell="a", method="constrained", variant="old", site_err_mm=1.0, lost_runs=1),
            dict(cell="a", method="constrained", variant="f2f", site_err_mm=2.0, lost_runs=0),
            dict(cell="b", method="constrained", variant="default", site_err_mm=1.6, lost_runs=0),
            dict(cell="b", method="constrained", variant="old", site_err_mm=1.0, lost_runs=0),
            dict(cell="c", method="constrained", variant="default", site_err_mm=0.5, lost_runs=1),
            dict(cell="c", method="constrained", variant="old", site_err_mm=1.0, lost_runs=0),
            dict(cell="a", method="gradient", variant="default", site_err_mm=99.0, lost_runs=5),
        ]
    )
    t = criterion_table(agg).set_index("cell")
    assert t.loc["a", "best_other"] == "old" and t.loc["a", "ratio"] == pytest.approx(1.4)
    assert t.loc["a", "passed"]  # 1.4x the best, and no run lost that another keeps
    assert not t.loc["b", "passed"]  # 1.6x
    assert not t.loc["c", "passed"]  # better, but loses a run the old variant keeps
    assert list(t.index) == ["a", "b", "c"]  # gradient-only rows are not judged


def _diagnostics(sensitivity_mm, **changes):
    from geotrack.tracker import FrameDiagnostics, FrameStatus, frame_issues, frame_status

    out = []
    opt = geotrack.TrackerOptions()
    for s in sensitivity_mm:
        evidence = dict(constraint_distance_m=float("nan"), ncc=0.95, ncc_min=0.9)
        evidence.update(visible_fraction=0.9, texture=1.0, sensitivity_m=s / 1000.0)
        d = FrameDiagnostics(
            iterations=3,
            residual=0.01,
            n_points=500,
            status=FrameStatus.OK,
            seconds=0.0,
            **{**evidence, **changes},
        )
        issues = frame_issues(d, opt)
        out.append(dataclasses.replace(d, issues=issues, status=frame_status(issues)))
    return out


def _columns(diags, site, mpjpe, scene="s"):
    from experiments.methods import _diagnostic_columns  # what the runs write

    cols = {f"diag_{k}": v for k, v in _diagnostic_columns(diags).items()}
    return pd.DataFrame(
        {
            "scene": scene,
            "variant": "default",
            "frame": np.arange(1, len(diags) + 1),
            "status": [d.status.name for d in diags],
            "site_err_mm": site,
            "mpjpe_mm": mpjpe,
            **cols,
        }
    )


def test_rescore_with_the_default_options_gives_the_recorded_status():
    diags = _diagnostics([1.0, 9.0, 1.0])
    diags += _diagnostics([1.0], issues=("diverged",))  # a solver event is kept
    diags += _diagnostics([1.0], constraint_distance_m=0.01, active_limits=("knee",))
    diags += _diagnostics([1.0], check_distance_m=0.03)  # a gradient-only run off its locus
    frames = _columns(diags, site=[1.0] * 6, mpjpe=[1.0] * 6)
    recorded = frames["status"] != "OK"
    assert list(recorded) == [False, True, False, True, True, True]
    alarm = robustness.rescore(frames, geotrack.TrackerOptions())
    np.testing.assert_array_equal(alarm, recorded)
    looser = geotrack.TrackerOptions(max_sensitivity_m=0.01, check_tolerance_m=0.05)
    assert list(robustness.rescore(frames, looser)) == [False, False, False, True, True, False]
    with pytest.raises(GeoTrackError, match="diag_"):
        robustness.rescore(frames.drop(columns=["diag_sensitivity_m"]), looser)
    # a checked site's bound (check_sensitivity_m) past the site bound: weakly_determined;
    # a table written before that field existed reads it as not measured
    checked = _columns(_diagnostics([1.0], check_sensitivity_m=0.01), site=[1.0], mpjpe=[1.0])
    assert list(checked["status"]) == ["DEGRADED"]
    assert list(robustness.rescore(checked, geotrack.TrackerOptions())) == [True]
    old = checked.drop(columns=["diag_check_sensitivity_m"])
    assert list(robustness.rescore(old, geotrack.TrackerOptions())) == [False]


def test_detector_sweep_trades_recall_for_false_alarms():
    # two bad frames (30 mm) with bounds 3 and 30 mm, two good ones (1 mm) with 1 and 8 mm
    a = _columns(_diagnostics([3.0, 30.0]), site=[30.0, 30.0], mpjpe=[1.0, 1.0], scene="a")
    b = _columns(_diagnostics([1.0, 8.0]), site=[1.0, 1.0], mpjpe=[1.0, 1.0], scene="b")
    sweep = robustness.detector_sweep(pd.concat([a, b]), bounds=(0.002, 0.005, 0.05))
    assert list(sweep["scene"]) == ["a", "b", "all"] * 3
    s = sweep.set_index(["bound_mm", "scene"])
    assert s.loc[(2.0, "all"), "recall"] == 1.0 and s.loc[(2.0, "all"), "false_alarm_rate"] == 0.5
    assert s.loc[(5.0, "a"), "recall"] == 0.5 and s.loc[(5.0, "b"), "false_alarm_rate"] == 0.5
    assert s.loc[(50.0, "all"), "recall"] == 0.0 and s.loc[(50.0, "all"), "false_alarm_rate"] == 0.0
    assert np.isnan(s.loc[(5.0, "b"), "recall"])  # no bad frame in b
    fig = robustness.sweep_figure(sweep, "test")
    assert len(fig.axes[0].lines) == 3 + 2  # a curve per scene and "all", two target lines


def test_bound_calibration_compares_the_bound_with_the_true_error(tmp_path):
    # scene a: good frames (1, 2 mm) with bounds 4 mm, bad ones (30, 40 mm) with 25 mm
    good = _diagnostics([3.0, 3.0], site_sensitivity_m=0.004)
    bad = _diagnostics([10.0, 10.0], site_sensitivity_m=0.025)
    a = _columns(good + bad, site=[1.0, 2.0, 30.0, 40.0], mpjpe=[1.0] * 4, scene="a")
    # scene b: the same errors, every frame with the same bound: no separation
    same = _diagnostics([5.0] * 4, site_sensitivity_m=0.01)
    b = _columns(same, site=[1.0, 2.0, 30.0, 40.0], mpjpe=[1.0] * 4, scene="b")
    b.loc[3, "frame"] = 12  # a bad frame late in the clip
    table = robustness.bound_calibration(pd.concat([a, b], ignore_index=True))
    t = table.set_index("scene")
    assert list(t.index) == ["a", "b"] and set(t["frames"]) == {4}
    assert t.loc["a", "site_covered"] == 0.5  # 1/4, 2/4 within; 30/25, 40/25 not
    assert t.loc["a", "site_ratio_p50"] == pytest.approx(np.median([0.25, 0.5, 1.2, 1.6]))
    assert t.loc["a", "site_bound_good_mm"] == pytest.approx(4.0)
    assert t.loc["a", "site_bound_bad_mm"] == pytest.approx(25.0)
    assert t.loc["a", "site_auc"] == 1.0 and t.loc["b", "site_auc"] == 0.5
    assert t.loc["a", "body_covered"] == 1.0 and t.loc["a", "body_auc"] == 1.0
    assert t.loc["a", "good_in_first_10"] == 1.0 and t.loc["b", "good_in_first_10"] == 1.0
    assert t.loc["a", "check_frames"] == 0 and np.isnan(t.loc["a", "check_covered"])
    robustness._write_detector(tmp_path, "x", a)
    written = pd.read_csv(tmp_path / "robustness_x_calibration.csv")
    assert written.loc[0, "site_covered"] == 0.5
