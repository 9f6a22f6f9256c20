"""pytest-benchmark cases of the flow-then-fit stages (speed lives here, never in asserts),
and the bench CLI's refusal of bad options.

Run the timings with ``python -m pytest tests/benchmarks --benchmark-enable``; under the
project's default ``--benchmark-disable`` each case runs once as a plain test.
"""

import cv2
import numpy as np
import pandas as pd
import pytest

import geotrack
from experiments import bench
from geotrack.baselines import DENSE_METHODS, KLTOptions
from geotrack.baselines.fit import fit_to_targets, project_points
from geotrack.baselines.flow import dense_flow
from geotrack.baselines.klt import detect_features, track_features
from geotrack.visibility import ModelRenderer
from tests.geotrack.conftest import ARM_Q0, ARM_XML, look_at

SHIFT = (2, 1)  # (du, dv) pixels


@pytest.fixture(scope="module")
def pair():
    """A 320x240 random texture (~3 px correlation length) and its copy shifted by SHIFT."""
    rng = np.random.default_rng(1234)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 1.5)
    img = np.clip((img - img.mean()) / img.std() * 45 + 128, 0, 255).astype(np.uint8)
    return img, np.roll(img, SHIFT[::-1], axis=(0, 1))


@pytest.fixture(scope="module")
def arm_problem():
    """The test arm at 320x240: visible points at ARM_Q0 and exact targets of a small motion."""
    body = geotrack.BodyModel.from_xml(ARM_XML)
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 320, 240)
    renderer = ModelRenderer(body, camera)
    try:
        points = renderer.visible_points(ARM_Q0, erosion_px=2)[0]
    finally:
        renderer.close()
    q1 = ARM_Q0 + np.array([0.02, -0.015, 0.03, -0.02, 0.025])
    return body, camera, points, project_points(body, camera, q1, points), q1


@pytest.mark.parametrize("method", DENSE_METHODS)
def test_bench_dense_flow(benchmark, method, pair):
    flow_fn = dense_flow(method)
    flow = benchmark(flow_fn, *pair)
    assert flow.shape == (240, 320, 2) and np.all(np.isfinite(flow))


def test_bench_klt(benchmark, pair):
    opt = KLTOptions()
    mask = np.ones(pair[0].shape, bool)

    def klt():
        corners = detect_features(pair[0], mask, np.zeros((0, 2)), opt, opt.max_features)
        return corners, track_features(pair[0], pair[1], corners, opt)

    corners, (tracked, ok) = benchmark(klt)
    assert len(corners) > 100 and ok.mean() > 0.8


def test_bench_fit(benchmark, arm_problem):
    body, camera, points, targets, q1 = arm_problem
    fit = benchmark(fit_to_targets, body, camera, ARM_Q0, points, targets)
    assert len(points) > 2000  # the arm covers ~2–3 k pixels at 320x240
    np.testing.assert_allclose(fit.qpos, q1, atol=1e-6)


def test_bench_visible_points(benchmark, arm_problem):
    """The per-frame render of the model (segmentation + depth) both baselines pay."""
    body, camera, *_ = arm_problem
    renderer = ModelRenderer(body, camera)
    try:
        points = benchmark(renderer.visible_points, ARM_Q0, erosion_px=2)[0]
    finally:
        renderer.close()
    assert len(points) > 2000


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--scene", "moon"], "unknown --scene 'moon'; valid: door, door-full, lift, ski, walk"),
        (["--width", "320"], "both --width and --height"),
        (["--frames", "2"], "at least 3"),
        (["--methods", "dis-slow"], "valid: paper-constrained"),
        (["--repeat", "0"], "positive integer"),
    ],
)
def test_bench_cli_refuses_bad_options(argv, match, capsys):
    assert bench.main(argv) == 1
    assert match in capsys.readouterr().err


@pytest.mark.slow
def test_bench_cli_writes_the_table(tmp_path, capsys):
    """End to end on 3 tiny door frames: one geotrack method, one baseline, its flow alone."""
    argv = ["--frames", "3", "--width", "160", "--height", "120", "--repeat", "1"]
    argv += ["--methods", "constrained,dis-medium", "--no-scaling", "--out", str(tmp_path)]
    assert bench.main(argv) == 0
    table = pd.read_csv(tmp_path / "door.csv")
    assert list(table["method"]) == ["constrained", "dis-medium", "flow-only:dis-medium"]
    assert table.loc[0, "ratio_to_constrained"] == 1.0
    assert (table["ms_min"] <= table["ms_median"]).all()
    assert (table["ms_median"] <= table["ms_max"]).all()
    dis = table.loc[1]
    assert 0 < dis["flow_ms_median"] < dis["ms_median"]
    assert np.isfinite(dis["site_err_mm"]) and np.isfinite(dis["mpjpe_mm"])
    assert "geotrack constrained / dis-medium" in capsys.readouterr().out
