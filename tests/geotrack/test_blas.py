"""geotrack pins OpenBLAS's kernels to the reference ones before numpy loads them
(geotrack/_blas.py): each case runs in a fresh interpreter, since OpenBLAS reads
``OPENBLAS_CORETYPE`` only once, when it is loaded."""

import os
import subprocess
import sys

import pytest

from geotrack import _blas

_PROBE = (
    "import {first}, os, threadpoolctl; "
    "print(os.environ.get('OPENBLAS_CORETYPE')); "
    "print(sorted({{i.get('architecture') for i in threadpoolctl.threadpool_info() "
    "if i.get('internal_api') == 'openblas'}}))"
)
_APPLIES = sys.platform.startswith("linux") and os.uname().machine == "x86_64" and _blas._has_avx2()


def _run(first: str, **env) -> tuple[str, str]:
    environ = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | env
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(first=first)],
        env=environ, capture_output=True, text=True, check=True,
    )  # fmt: skip
    value, kernels = out.stdout.strip().splitlines()
    return value, kernels


@pytest.mark.skipif(not _APPLIES, reason="the pin applies to Linux x86-64 CPUs with AVX2")
@pytest.mark.parametrize("first", ["geotrack", "sim_scenes"])
def test_importing_geotrack_first_loads_the_reference_kernels(first):
    """sim_scenes too (its IK depends on the kernels; it imported numpy first until
    2026-12-21, and an AVX-512 machine then rendered other scenes)."""
    value, kernels = _run(first)
    assert value == _blas.REFERENCE_CORETYPE
    assert kernels == str([_blas.REFERENCE_CORETYPE])


def test_a_value_the_user_set_is_kept():
    value, _ = _run("geotrack", OPENBLAS_CORETYPE="Prescott")
    assert value == "Prescott"


def test_nothing_is_set_once_numpy_is_loaded():
    value, _ = _run("numpy, geotrack")
    assert value == "None"
