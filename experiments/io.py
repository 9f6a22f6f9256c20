"""Atomic result files: every writer goes to a temporary file in the target directory and
``os.replace``-s it into place, so a reader never sees a half-written file and a crash
leaves the previous version intact. The writers live in :mod:`geotrack.io` (the command
line uses them too); this module adds figures."""

from __future__ import annotations

from pathlib import Path

from geotrack.io import atomic_path, write_csv, write_json, write_text

__all__ = ["atomic_path", "write_text", "write_json", "write_csv", "save_figure"]


def save_figure(fig, path, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix, 130 dpi by default)."""
    kwargs.setdefault("dpi", 130)
    kwargs.setdefault("bbox_inches", "tight")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return Path(path)
