"""A wrong or unusable ``MUJOCO_GL`` ends a command with one line naming the backends and
their packages, never a traceback (run in subprocesses: MuJoCo reads MUJOCO_GL once, at
import)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from geotrack.errors import GeoTrackError, GLBackendError

ROOT = Path(__file__).resolve().parents[2]


def _run(argv: list[str], tmp_path, **env) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    environ.update(GEOTRACK_CACHE=str(tmp_path / "cache"), PYTHONPATH=str(ROOT), **env)
    return subprocess.run(
        [sys.executable, *argv], env=environ, capture_output=True, text=True, timeout=300
    )


_RENDER = ["-m", "sim_scenes", "render", "ski", "--frames", "2", "--width", "64"]
_RENDER += ["--height", "48", "--no-cache"]


def test_an_unknown_backend_is_one_line_naming_the_valid_ones(tmp_path):
    proc = _run([*_RENDER, "--out", str(tmp_path / "out")], tmp_path, MUJOCO_GL="bogus")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1, proc.stderr  # before: a MuJoCo RuntimeError traceback
    line = proc.stderr.strip()
    assert line.startswith("error: MUJOCO_GL='bogus' is not an OpenGL backend MuJoCo knows")
    for name in ("MUJOCO_GL=egl", "MUJOCO_GL=osmesa", "MUJOCO_GL=glfw", "libegl1", "libosmesa6"):
        assert name in line


def test_glfw_without_a_display_is_one_line(tmp_path):
    proc = _run([*_RENDER, "--out", str(tmp_path / "out")], tmp_path, MUJOCO_GL="glfw")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1, proc.stderr  # no GLFW warnings, no traceback
    line = proc.stderr.strip()
    assert "GLFW needs a display" in line and "MUJOCO_GL=egl" in line and "libosmesa6" in line


_LIBRARY = """
import sys
import numpy as np
import geotrack
from geotrack.errors import GLBackendError
from geotrack.visibility import ModelRenderer
from tests.geotrack.conftest import ARM_XML, look_at

arm = geotrack.BodyModel.from_xml(ARM_XML)  # everything but rendering still works
print(arm.body_positions(np.zeros(arm.nq)).shape)
try:
    ModelRenderer(arm, look_at([0.3, -0.75, 0.3], [0.3, 0, 0], 32, 24))
except GLBackendError as err:
    print(err)
"""


def test_a_library_user_gets_the_same_error_from_the_tracker_s_renderer(tmp_path):
    proc = _run(["-c", _LIBRARY], tmp_path, MUJOCO_GL="bogus")
    assert proc.returncode == 0, proc.stderr
    shape, message = proc.stdout.strip().splitlines()
    assert shape == "(3, 3)"
    assert message.startswith("MUJOCO_GL='bogus' is not an OpenGL backend MuJoCo knows")
    assert proc.stderr == ""


def test_the_gl_error_is_a_geotrack_error_and_a_runtime_error():
    err = GLBackendError("x")
    assert isinstance(err, GeoTrackError) and isinstance(err, RuntimeError)


@pytest.mark.parametrize("value", ["egl", "EGL ", "osmesa", "glfw", "disable"])
def test_values_mujoco_accepts_are_not_refused(value):
    from geotrack import _gl

    assert _gl._accepted(value.strip().lower())
