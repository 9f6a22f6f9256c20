"""Render throughput of the ski scene (RGB + depth + segmentation of one frame).

Run with ``pytest tests/benchmarks --benchmark-enable``; with the default
``--benchmark-disable`` each benchmark runs once as a smoke test.
"""

import pytest

import geotrack  # noqa: F401  (OpenGL backend before mujoco)
from sim_scenes import _render, body, ski
from sim_scenes._scene import Motion


def _renderer(width, height):
    motion: Motion = ski.build(n_frames=2, width=width, height=height, fps=30.0, seed=0)
    root = body.merge(body.parse(motion.scene_xml), body.parse(motion.body_xml))
    _render.add_camera(root, motion.camera)
    scene = _render.compile_xml(body.to_string(root), "ski scene")
    _render.set_lighting(scene, True)
    body_model = _render.compile_xml(motion.body_xml, "ski body")
    return _render.SceneRenderer(scene, body_model, width, height), motion.qpos


@pytest.mark.parametrize(("width", "height"), [(640, 480), (320, 240)])
def test_render_frame_throughput(benchmark, width, height):
    renderer, qpos = _renderer(width, height)
    with renderer:

        def frame():
            renderer.set_pose(qpos[1])
            return renderer.render()

        rgb, depth, seg = benchmark(frame)
    assert rgb.shape == (height, width, 3) and (seg >= 0).sum() > 0
