"""examples/own_video.py, short: a rendered door clip written as a user's files (H.264
video, camera JSON, model file, q0 and constraints JSON), tracked by the command line
alone, compared with the Python API on the same (lossless) frames."""

import importlib.util
import subprocess
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parents[2] / "examples" / "own_video.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("own_video", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_the_command_line_matches_the_api_on_a_lossy_video(example, tmp_path):
    pytest.importorskip("sim_scenes")
    cmd = example.write(tmp_path, frames=46, width=320, height=240)
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    res = example.compare(tmp_path)
    assert res["frames"] == 46 and res["site"] == ["grip_r"]
    # Measured 2026-12-15 (46 frames, 320x240, crf 4, dev seeds 0/1/2): CLI 0.224 / 0.165 /
    # 0.191 mm, API 0.186 / 0.143 / 0.201 mm, ratio 1.20 / 1.16 / 0.95; the video's PSNR
    # 37.5 dB (yuv420p). Done-when bar: ratio <= 1.5; regression bar on the CLI's error 1.5x.
    assert res["ratio"] <= 1.5
    assert res["cli_site_err_mm"] < 0.34
    assert res["video_psnr_db"] > 35
