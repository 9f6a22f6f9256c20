"""A registered scene's seed is the scene that ``results/`` was made from.

A seed's motion depends on the MuJoCo version (``sim_scenes._scene.REFERENCE_MUJOCO``): the
door's reach is solved clear of the door with MuJoCo's geom distances, and a seed whose
first draw fails a check takes the next one. ``reference_scenes.json`` holds, for a few
seeds, the draw that passed and the exact trajectory at three frames, made with the pinned
versions (``constraints.txt``). With MuJoCo 4.2.0 the door's seed 0 is another draw and
every door seed's trajectory moves (measured: see the file's ``note``), so these tests fail
there instead of every number in ``results/`` moving without a word.
"""

import importlib
import json
import logging
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

import geotrack  # noqa: F401  (OpenGL backend before mujoco)
from geotrack import _blas
from sim_scenes import _scene

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = json.loads(Path(__file__).with_name("reference_scenes.json").read_text())
# The same code, versions and CPU give the same trajectory to the last bit; other CPUs may
# round differently inside the IK's least squares (OpenBLAS's AVX-512 kernels moved the door
# by up to 8 mrad: geotrack/_blas.py pins the AVX2 ones). 1 um / 1 urad is far below what a
# MuJoCo change did (see the file's note) and far above rounding.
ATOL = 1e-6


@pytest.mark.parametrize(
    "case", REFERENCE["scenes"], ids=[f"{c['scene']}-{c['seed']}" for c in REFERENCE["scenes"]]
)
def test_a_seed_gives_the_reference_scene(case):
    module = importlib.import_module(f"sim_scenes.{case['scene']}")
    d = module.DEFAULTS
    motion = module.build(
        n_frames=d["n_frames"],
        width=d["width"],
        height=d["height"],
        fps=d["fps"],
        seed=case["seed"],
    )
    why = (
        f"{case['scene']} seed {case['seed']} is not the reference scene with MuJoCo "
        f"{mujoco.__version__} (reference {REFERENCE['mujoco']}); install the pinned versions: "
        "pip install -c constraints.txt -e . (and, on an AVX-512 CPU, the reference BLAS "
        f"kernels: OPENBLAS_CORETYPE={_blas.REFERENCE_CORETYPE}, which import geotrack sets "
        "before numpy loads; in effect here: "
        f"{os.environ.get('OPENBLAS_CORETYPE')})"
    )
    assert motion.params.get("attempt") == case["attempt"], why
    qpos = motion.qpos[case["frames"]]
    np.testing.assert_allclose(qpos, case["qpos"], rtol=0, atol=ATOL, err_msg=why)


def test_the_reference_file_and_constraints_pin_the_same_mujoco():
    pins = [
        line.split("#")[0].strip() for line in (ROOT / "constraints.txt").read_text().splitlines()
    ]
    assert f"mujoco=={_scene.REFERENCE_MUJOCO}" in pins
    assert REFERENCE["mujoco"] == _scene.REFERENCE_MUJOCO


def test_another_mujoco_is_named_in_a_warning(monkeypatch, caplog):
    _scene.check_reference_mujoco.cache_clear()
    monkeypatch.setattr(mujoco, "__version__", "0.0.1")
    try:
        with caplog.at_level(logging.WARNING, logger=_scene.__name__):
            assert _scene.check_reference_mujoco() is False
            assert _scene.check_reference_mujoco() is False  # warned once per process
    finally:
        _scene.check_reference_mujoco.cache_clear()
    (record,) = caplog.records
    assert "MuJoCo 0.0.1" in record.getMessage()
    assert "constraints.txt" in record.getMessage()
