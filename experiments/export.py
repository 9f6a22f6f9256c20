"""Trajectory exports: joint-space CSV and TUM-format joint-centre trajectories.

``<method>_qpos.csv`` and ``tum/<method>/<body>.txt``, ``tum/<method>/site_<site>.txt``
in the formats of :mod:`geotrack.io` (the command line ``python -m geotrack track`` writes
the same files), e.g. ``evo_ape tum truth/site_grip_r.txt constrained/site_grip_r.txt -a``
checks a constrained site.
"""

from __future__ import annotations

from geotrack.io import qpos_columns, qpos_frame, tum_lines, write_qpos_csv, write_tum

__all__ = ["qpos_columns", "qpos_frame", "write_qpos_csv", "tum_lines", "write_tum"]
