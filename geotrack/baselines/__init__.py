"""Baselines a user would pick instead: dense optical flow or KLT features, then a model fit.

``track_flow`` (DIS presets, Farneback) and ``track_klt`` have the API of
:func:`geotrack.track` and return its ``TrackResult``; ``FlowTracker`` and ``KLTTracker``
are their streaming forms (``.step(frame)``, like :class:`geotrack.Tracker`), run over a
video by the same per-frame driver (:func:`geotrack.tracker.drive`). ``BASELINES`` maps
method ids ("dis-ultrafast", "dis-fast", "dis-medium", "farneback", "klt") to ready
callables. See :mod:`geotrack.baselines.fit` for the fit (eq. 9 with flow rows in place
of gradient rows).
"""

from geotrack.baselines.fit import FitOptions
from geotrack.baselines.flow import DENSE_METHODS
from geotrack.baselines.klt import KLTOptions
from geotrack.baselines.track import (
    BASELINES,
    FlowFitOptions,
    FlowFrameDiagnostics,
    FlowTracker,
    KLTFitOptions,
    KLTTracker,
    track_flow,
    track_klt,
)

__all__ = [
    "BASELINES",
    "DENSE_METHODS",
    "FitOptions",
    "FlowFitOptions",
    "FlowFrameDiagnostics",
    "FlowTracker",
    "KLTFitOptions",
    "KLTTracker",
    "KLTOptions",
    "track_flow",
    "track_klt",
]
