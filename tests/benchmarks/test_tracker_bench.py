"""Time per frame of the tracker's stages on the textured test arm at 320x240.

Run with ``pytest tests/benchmarks/test_tracker_bench.py --benchmark-enable``; in the normal
test run the benchmarks execute once, as smoke tests.
"""

import numpy as np
import pytest

import geotrack
from geotrack.fusion import solve_stacked
from geotrack.gradients import brightness, inside, pyramid, sample, smooth, spatial_gradients
from geotrack.rows import constraint_rows, gradient_vectors, pixel_normal_equations, pixel_rows
from geotrack.visibility import ModelRenderer
from tests.geotrack.conftest import ARM_Q0, ARM_XML, arm_motion, look_at, render_clip


@pytest.fixture(scope="module")
def scene():
    body = geotrack.BodyModel.from_xml(ARM_XML)
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 320, 240)
    qpos = arm_motion(8)
    return body, camera, render_clip(body, camera, qpos), qpos


@pytest.fixture(scope="module")
def renderer(scene):
    body, camera, _, _ = scene
    r = ModelRenderer(body, camera)
    yield r
    r.close()


def _stack(frame):
    out = []
    for img in pyramid(smooth(brightness(frame), 1.0), 3):
        ex, ey = spatial_gradients(img)
        out.append(np.dstack([img, ex, ey]))
    return out


def test_bench_points(benchmark, renderer):
    """Segmentation + depth render, erosion, back-projection (once per frame)."""
    pts = benchmark(renderer.visible_points, ARM_Q0, erosion_px=1)[0]
    assert len(pts) > 3000


def test_bench_gradients(benchmark, scene):
    """Brightness, σ = 1 smoothing, 3-level pyramid, central differences (once per frame)."""
    levels = benchmark(_stack, scene[2][1])
    assert [lv.shape for lv in levels] == [(240, 320, 3), (120, 160, 3), (60, 80, 3)]


def test_bench_rows(benchmark, scene, renderer):
    """Kinematics, Jacobians, projection, sampling and the rows Gᵀ R J (per iteration)."""
    body, camera, frames, _ = scene
    pts = renderer.visible_points(ARM_Q0, erosion_px=1)[0]
    order = np.argsort(pts.body, kind="stable")
    pts = pts.subset(order)
    stack = _stack(frames[1])[0]

    def rows():
        xpos, xmat, jacp, jacr = body.body_jacobians(ARM_Q0)
        pw = pts.world(xpos, xmat)
        pc = camera.to_camera(pw)
        uv = camera.project_camera(pc)
        ok = inside(uv, camera.width, camera.height)
        s = sample(stack, uv[ok])
        G = gradient_vectors(camera, pc[ok], s[:, 1], s[:, 2])
        return pixel_rows(G, camera.R, pts.body[ok], pw[ok], xpos, jacp, jacr)

    A = benchmark(rows)
    assert A.shape == (len(pts), 5)


def test_bench_pixel_normal_equations(benchmark, scene, renderer):
    """The pixel block's normal equations per body, without the rows (per iteration)."""
    body, camera, frames, _ = scene
    pts = renderer.visible_points(ARM_Q0, erosion_px=1)[0]
    pts = pts.subset(np.argsort(pts.body, kind="stable"))
    stack = _stack(frames[1])[0]
    xpos, xmat, jacp, jacr = body.body_jacobians(ARM_Q0)
    pw = pts.world(xpos, xmat)
    pc = camera.to_camera(pw)
    s = sample(stack, camera.project_camera(pc))
    G = gradient_vectors(camera, pc, s[:, 1], s[:, 2])
    r, rho = s[:, 0] - 0.5, np.ones(len(pts))
    args = (G, camera.R, pts.body, pw, xpos, jacp, jacr, r, rho, pts.segments)
    M, g, sq = benchmark(pixel_normal_equations, *args)
    assert M.shape == (5, 5) and np.all(np.isfinite(g)) and sq > 0


def test_bench_solve(benchmark, scene):
    """The stacked solve of eq. (9) with two constraint rows (per iteration)."""
    body = scene[0]
    rng = np.random.default_rng(1234)
    A = rng.normal(size=(3500, body.n_dofs))
    r = rng.normal(size=3500)
    palm = body.site_positions(ARM_Q0, ["palm"])[0]
    cons = [
        geotrack.SiteConstraint(
            "palm",
            geotrack.Curve(
                geotrack.Cylinder([0, 0, 0], [0, 0, 1], np.hypot(*palm[:2])),
                geotrack.Plane([0, 0, 1], palm[2]),
            ),
        )
    ]

    def solve():
        C, c, w = constraint_rows(body, ARM_Q0, cons)
        return solve_stacked(A, r, np.ones(3500), C, c, w, damping=1e-4)[0]

    assert np.all(np.isfinite(benchmark(solve)))


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_bench_track_frame(benchmark, scene, preset):
    """Whole frames: ``track`` on 8 frames (time / 8 = per-frame cost incl. setup)."""
    body, camera, frames, qpos = scene
    options = geotrack.TrackerOptions.paper() if preset == "paper" else geotrack.TrackerOptions()
    res = benchmark.pedantic(
        geotrack.track,
        args=(frames, camera, body, qpos[0]),
        kwargs={"options": options},
        rounds=1,
        iterations=1,
    )
    assert res.qpos.shape == (8, 5)
