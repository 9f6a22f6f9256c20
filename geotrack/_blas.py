"""Pin OpenBLAS's kernels to the ones ``results/`` was made with, before numpy loads them.

OpenBLAS (numpy's and scipy's BLAS in their wheels) picks its kernels for the CPU at load
time, and its AVX-512 kernels ("SkylakeX") round differently from the AVX2 ones
("Haswell"). The scenes' inverse kinematics amplify that rounding: on an AVX-512 machine a
door seed's trajectory moved by up to 8 mrad, and section 3's estimates on the whole-body
door by tens of millimetres (docs/facts.md, "The BLAS kernels"). With the Haswell kernels
the same machine reproduced ``results/door/``'s trajectories to the last bit and the
benchmark's ``constrained`` rows to 4-6 significant digits.

OpenBLAS reads ``OPENBLAS_CORETYPE`` once, when it is loaded, so this must run before numpy
is first imported: ``import geotrack`` does it first thing. It sets ``Haswell`` only on
Linux x86-64 CPUs that have AVX2 (the Haswell kernels need it), and only if the variable is
unset: a value the user set is honoured (e.g. ``OPENBLAS_CORETYPE=SkylakeX`` for the
machine's own kernels). If numpy was imported before geotrack, nothing can be changed and
nothing is done; the reference-scene test then names the fix.
"""

import os
import platform
import sys

__all__ = ["pin_kernels", "REFERENCE_CORETYPE"]

#: The OpenBLAS kernels ``results/`` was made with (AVX2).
REFERENCE_CORETYPE = "Haswell"


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return "avx2" in line.split()
    except OSError:
        pass
    return False


def pin_kernels() -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`REFERENCE_CORETYPE` where it applies (module
    docstring); return the value in effect (None: not set, OpenBLAS chooses)."""
    applies = (
        sys.platform.startswith("linux")
        and platform.machine() in ("x86_64", "AMD64")
        and "numpy" not in sys.modules
        and "OPENBLAS_CORETYPE" not in os.environ
    )
    if applies and _has_avx2():
        os.environ["OPENBLAS_CORETYPE"] = REFERENCE_CORETYPE
    return os.environ.get("OPENBLAS_CORETYPE")
