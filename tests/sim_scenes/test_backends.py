"""The OSMesa fallback renders the same scene as EGL (run in a subprocess: MuJoCo binds its
OpenGL backend once, at import)."""

import ctypes.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

_SCRIPT = """
import json, sys
import numpy as np
import sim_scenes
seq = sim_scenes.render("door", n_frames=2, width=160, height=120, cache=False)
np.save(sys.argv[1], seq.segmentation)
print(json.dumps({"backend": __import__("os").environ["MUJOCO_GL"]}))
"""


def _render_with(backend: str, out) -> dict:
    env = {**os.environ, "MUJOCO_GL": backend}
    proc = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.skipif(not ctypes.util.find_library("OSMesa"), reason="libOSMesa not installed")
def test_osmesa_fallback_matches_egl(tmp_path):
    assert _render_with("osmesa", tmp_path / "osmesa.npy")["backend"] == "osmesa"
    assert _render_with("egl", tmp_path / "egl.npy")["backend"] == "egl"
    a, b = np.load(tmp_path / "osmesa.npy"), np.load(tmp_path / "egl.npy")
    # same geometry, same camera: the body masks agree but for rasterisation ties on edges
    assert (a == b).mean() > 0.99
    assert (a >= 0).sum() > 1000
