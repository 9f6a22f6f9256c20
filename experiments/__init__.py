"""Experiments: metrics (pure), methods registry, runs, tables, figures, ablations.

Layers kept apart (as in evo): :mod:`experiments.metrics` is pure math; :mod:`experiments.runner`
runs registered methods and scores them; :mod:`experiments.run` is the CLI that writes files.
"""

import geotrack  # noqa: F401  (chooses the OpenGL backend before any module imports mujoco)
