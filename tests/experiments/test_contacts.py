"""experiments.contacts: scoring detected contacts against the true stance phases."""

import numpy as np
import pandas as pd
import pytest

from experiments.contacts import (
    detected_contacts,
    detection,
    hybrid_constraints,
    stance_points,
    true_contacts,
)


def _mask(t, *runs):
    m = np.zeros(t, bool)
    for a, b in runs:
        m[a : b + 1] = True
    return m


def test_perfect_detection():
    true = {"heel": _mask(30, (0, 9), (20, 29))}
    d = detection(true, {"heel": true["heel"].copy()})
    assert d["precision"] == d["recall"] == 1.0
    # the first stance is under way in frame 0 (no touch-down), the last lasts to the end
    assert d["touchdown_latency_frames"] == 0 and d["liftoff_latency_frames"] == 0
    assert d["stances"] == 2 and d["stances_missed"] == 0


def test_late_touch_down_and_early_lift_off_are_signed():
    true = {"heel": _mask(40, (5, 14), (25, 34))}
    found = {"heel": _mask(40, (7, 13), (26, 36))}  # +2 / -1, +1 / +2
    d = detection(true, found)
    assert d["touchdown_latency_frames"] == 1.5  # median of +2, +1
    assert d["liftoff_latency_frames"] == 0.5  # median of -1, +2
    assert d["touchdown_latency_max_frames"] == 2 and d["liftoff_latency_max_frames"] == 2
    tp = 7 + 9
    assert d["precision"] == pytest.approx(tp / (7 + 11))
    assert d["recall"] == pytest.approx(tp / 20)


def test_a_stance_nothing_overlaps_is_missed():
    true = {"heel": _mask(30, (2, 8), (15, 20)), "toe": _mask(30, (2, 8))}
    found = {"heel": _mask(30, (3, 8)), "toe": _mask(30, (2, 8))}
    d = detection(true, found)
    assert d["stances"] == 3 and d["stances_missed"] == 1
    assert d["precision"] == 1.0


def test_detected_contacts_reads_the_diagnostics_column():
    diag = {"contacts": np.array(["heel|toe", "", "toe"], dtype=object)}
    got = detected_contacts(diag, ["heel", "toe"])
    np.testing.assert_array_equal(got["heel"], [True, False, False])
    np.testing.assert_array_equal(got["toe"], [True, False, True])


class _LineModel:
    """A body whose site ``heel`` is at (q[0], 0, 0)."""

    def site_positions(self, q, sites):
        return np.array([[q[0], 0.0, 0.0] for _ in sites])


def _walk_like(t=30):
    import dataclasses

    import geotrack

    qpos = np.zeros((t, 1))
    qpos[:, 0] = np.arange(t) * 0.01  # the site moves 1 cm per frame ...
    qpos[5:15, 0] = 0.05  # ... but rests at 5 cm in frames 5-14
    qpos[20:28, 0] = 0.20  # and at 20 cm in frames 20-27
    stances = (
        geotrack.SiteConstraint(
            "heel", geotrack.FixedPoint([0.05, 0, 0]), active=_mask(t, (5, 14))
        ),
        geotrack.SiteConstraint(
            "heel", geotrack.FixedPoint([0.20, 0, 0]), active=_mask(t, (20, 27))
        ),
    )
    # looking along +x from (-2, 0, 0): camera z = world x
    axes = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    k = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
    camera = geotrack.Camera(k, axes, np.array([0.0, 0.0, 2.0]), 640, 480)

    @dataclasses.dataclass
    class Seq:
        qpos: np.ndarray
        constraints: tuple
        camera: object

    return Seq(qpos, stances, camera)


def test_the_hybrids_swap_the_timing_and_the_points():
    seq, model = _walk_like(), _LineModel()
    found = {"heel": _mask(30, (6, 16), (2, 3))}  # late, long, and a false contact early
    auto = seq.qpos.copy()
    auto[5:17, 0] = 0.07  # the automatic track held the heel 2 cm off
    hy = hybrid_constraints(seq, model, found, auto)
    # found timing, true points: the found runs, each at the point of the stance it
    # overlaps (the false contact at frames 2-3 takes the nearest stance's point)
    timing = sorted(hy["found-timing"], key=lambda c: np.flatnonzero(c.active)[0])
    np.testing.assert_array_equal(timing[0].active, _mask(30, (2, 3)))
    np.testing.assert_array_equal(timing[1].active, _mask(30, (6, 16)))
    assert [c.surface.point[0] for c in timing] == [0.05, 0.05]
    # true timing, found points: the true stances, at the automatic track's mean over the
    # frames it held them (the second stance was never found: the track there)
    points = hy["found-points"]
    np.testing.assert_array_equal(points[0].active, seq.constraints[0].active)
    assert points[0].surface.point[0] == pytest.approx(0.07)
    assert points[1].surface.point[0] == pytest.approx(0.20)
    # stance points: 2 cm off, all of it along the viewing ray of a camera on the x axis
    true = true_contacts(seq, ["heel"])
    sp = stance_points(seq, model, true, found, auto)
    assert sp["stance_point_err_mm"] == pytest.approx(20.0)
    assert sp["stance_point_depth_mm"] == pytest.approx(20.0)


def test_the_walk_is_scored_with_its_intermittent_contacts(tmp_path, monkeypatch):
    """``experiments.run walk`` end to end on a tiny clip: the scheduled fixed points are
    scored only in their frames, and ``estimated`` (the prior's contacts) reports them."""
    from experiments.run import run_scene

    monkeypatch.setenv("GEOTRACK_CACHE", str(tmp_path / "cache"))
    res = run_scene(
        "walk",
        n_frames=24,
        width=160,
        height=120,
        methods=["constrained", "estimated"],
        progress=False,
        figures=False,
        videos=False,
    )
    frames = res.metrics
    true = true_contacts(res.sequence, ["heel_r"])["heel_r"]
    assert true.any() and not true.all()  # the right foot lands during the clip
    held = frames[frames.method == "constrained"]
    viol = held["site_heel_r_violation_mm"].to_numpy()
    assert np.isnan(viol[~true]).all() and np.isfinite(viol[true]).all()
    # the true fixed points hold their sites (measured below 0.01 mm)
    assert np.nanmax(viol) < 1.0
    auto = frames[frames.method == "estimated"]
    assert "diag_contacts" in auto and auto["diag_contacts"].iloc[0]  # contacts at frame 0


@pytest.mark.slow
def test_the_thresholds_find_the_walks_stances():
    """Regression bar, walk seed 1, first 90 frames (dev seed; 640x480, 60 fps): the
    automatic contacts by the default rule (thresholds, points refined while planted)
    against the same with the image test on. Measured 2026-12-15 with the
    constant-velocity prediction: recall 1.0 against 0.796, precision 0.958 against
    0.923, MPJPE 5.11 against 22.3 mm (gradient-only 3.88, the true schedule 2.47 mm).
    Bars: recall and precision 0.04 below the measured values, MPJPE 15 % above.
    Re-measured 2026-12-20 with the edge margin (``TrackerOptions.edge_margin_px``): recall
    1.0 and precision 0.958 for both rules, MPJPE 5.48 against 5.47 mm: the image test no
    longer loses stances on this clip, so the default rule is required to be at least as
    good (it was better); the bars stay."""
    import geotrack
    import sim_scenes
    from experiments import methods as M
    from experiments.contacts import always_on
    from experiments.runner import run_method

    seq = sim_scenes.render("walk", seed=1, n_frames=90)
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    sites = [c.site for c in always_on(seq, model)]
    true = true_contacts(seq, sites)
    orig = M.contact_options
    got = {}
    for name, changes in (("thresholds", {}), ("image", {"test_speed_m_s": 0.3})):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(M, "contact_options", lambda ctx, c=changes, **kw: orig(ctx, **c, **kw))
            r = run_method(seq, "estimated", model=model, progress=False)
        d = detection(true, detected_contacts(r.output.diagnostics, sites))
        got[name] = (d["recall"], d["precision"], r.summary["mpjpe_mm"])
    recall, precision, mpjpe = got["thresholds"]
    assert recall >= 0.96 and recall >= got["image"][0]
    assert precision >= 0.92
    assert mpjpe <= 5.9


@pytest.mark.slow
@pytest.mark.parametrize("seed, bar_mm", [(4, 20.0), (6, 50.0)])
def test_the_true_schedule_holds_the_walks_that_a_far_switch_on_lost(seed, bar_mm):
    """Regression bar, walk dev seeds 4 and 6, whole clip, the true schedule: a foot lost
    in its swing gets its fixed point 65-90 cm away. Before the hold-back (a switch-on that
    fails the solve is held back) and the re-key (the pulled leg keyed again) both runs
    were lost, at 367 and 310 mm MPJPE. Measured since: 12.5 and 37.8 mm, never above the
    100 mm loss line; bars 20 and 50 mm (the walk's per-seed numbers move by a few mm with
    any change that touches a frame)."""
    import sim_scenes
    from experiments.runner import run_method

    seq = sim_scenes.render("walk", seed=seed)
    r = run_method(seq, "constrained", progress=False)
    assert r.summary["lost_frame"] == -1
    assert r.summary["mpjpe_mm"] <= bar_mm


@pytest.mark.slow
def test_the_swinging_foot_that_took_a_wrong_key_is_not_ok():
    """Regression bar, walk dev seed 2, 90 frames, the true schedule: at frames 72-73 the
    right foot's correlation with its key fell from its usual 0.99 to 0.66 and 0.58 (above
    ``degraded_ncc``), the foot was re-keyed 30 mm off, and from frame 74 it matched its
    wrong key again, 30-51 mm off with status OK. Measured 2026-12-24: with the fall test
    (``ncc_fall_factor``) all 17 frames over 20 mm (73-89) are flagged (73 ``part_drop``,
    then 16 ``part_unconfirmed``: the anchor never confirms the new key), and 10 of the 71
    frames within 5 mm, as without it; with ``ncc_fall_factor=inf`` 4 of the 17.
    Bars: 16 of the 17, at most 15 alarms on good frames, 10 ``part_unconfirmed``."""
    import math

    import sim_scenes
    from experiments.robustness import detector_table
    from experiments.runner import run_method

    seq = sim_scenes.render("walk", seed=2, n_frames=90)
    got = {}
    for name, changes in (("default", None), ("off", {"ncc_fall_factor": math.inf})):
        r = run_method(seq, "constrained", options_overrides=changes, progress=False)
        t = detector_table(r.frames.assign(variant=name)).iloc[0]
        got[name] = (t["bad"], t["alarms_on_bad"], t["alarms_on_good"])
        if name == "default":
            issues = r.frames.loc[r.frames["site_err_mm"] > 20, "diag_issues"].fillna("")
    n_bad, flagged, false_alarms = got["default"]
    assert n_bad >= 15  # the error itself (measured 17 frames)
    assert flagged >= n_bad - 1 and false_alarms <= 15
    assert issues.str.contains("part_unconfirmed").sum() >= 10
    assert got["off"][1] <= n_bad // 2  # the rule is what flags them (measured 4)


def test_options_change_every_tracker_of_the_contacts_study(tmp_path, monkeypatch, capsys):
    """``python -m experiments.contacts --options FILE``: the fields reach every tracker's
    run and the CSV says which were changed; a bad file is one line before any render."""
    import json

    from experiments import contacts

    monkeypatch.setenv("GEOTRACK_CACHE", str(tmp_path / "cache"))
    good = tmp_path / "options.json"
    good.write_text(json.dumps({"rekey_rotation_deg": 8.0}))
    seen = []
    real = contacts.run_method

    def spy(seq, method, **kw):
        seen.append((method, kw.get("options_overrides")))
        return real(seq, method, **kw)

    monkeypatch.setattr(contacts, "run_method", spy)
    out = tmp_path / "walk.csv"
    argv = ["--seeds", "0", "--frames", "6", "--options", str(good), "--out", str(out)]
    assert contacts.main(argv) == 0
    assert sorted(m for m, _ in seen) == ["constrained", "constrained", "estimated", "gradient"]
    assert all(o == {"rekey_rotation_deg": 8.0} for _, o in seen)
    table = pd.read_csv(out)
    assert list(table["tracker"]) == ["gradient", "always-on", "schedule", "automatic"]
    assert set(table["options"]) == {'{"rekey_rotation_deg": 8.0}'}
    # the loss detector's counts per run: frames 1-5 scored (frame 0 is the given pose)
    for bad, flagged, good, alarms in table[
        ["bad_frames", "bad_flagged", "good_frames", "good_flagged"]
    ].itertuples(index=False):
        assert 0 <= flagged <= bad and 0 <= alarms <= good and bad + good <= 5
    # measured (seed 0, 6 frames): every contact site on the floor in every frame pulls the
    # swinging foot down, 5 of 5 frames bad and all of them flagged; the true schedule's 5
    # frames are good
    rows = table.set_index("tracker")
    assert rows.loc["always-on", "bad_frames"] >= 3
    assert rows.loc["always-on", "bad_flagged"] == rows.loc["always-on", "bad_frames"]
    assert rows.loc["schedule", "good_frames"] >= 3
    capsys.readouterr()

    for text, match in [
        ('{"rekey_degrees": 8}', "unknown option"),
        ('{"preset": "paper"}', "preset"),
        ('{"rekey_rotation_deg": -1}', "rekey_rotation_deg"),
        ("[8]", "JSON object"),
    ]:
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        seen.clear()
        assert contacts.main(["--seeds", "0", "--frames", "6", "--options", str(bad)]) == 1
        err = capsys.readouterr().err
        assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
        assert seen == []  # refused before anything ran
