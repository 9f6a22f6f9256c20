"""Atomic result files: every writer goes to a temporary file in the target directory and
``os.replace``-s it into place, so a reader never sees a half-written file and a crash
leaves the previous version intact. The writers live in :mod:`geotrack.io` (the command
line uses them too); this module adds figures."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from geotrack.io import atomic_path, write_csv, write_json, write_text

__all__ = ["atomic_path", "staged_dir", "write_text", "write_json", "write_csv", "save_figure"]


def save_figure(fig, path, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix, 130 dpi by default)."""
    kwargs.setdefault("dpi", 130)
    kwargs.setdefault("bbox_inches", "tight")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return Path(path)


@contextlib.contextmanager
def staged_dir(out) -> Iterator[Path]:
    """Yield a temporary directory inside ``out``; on success its files move into ``out``.

    A command writes all its outputs there, so an interrupt or a crash leaves ``out`` as it
    was (the temporary directory is removed) instead of half of a new set of files.
    Sub-directories are moved file by file (existing files in ``out`` are replaced).
    """
    import shutil

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    try:
        yield tmp
        for f in sorted(p for p in tmp.rglob("*") if p.is_file()):
            target = out / f.relative_to(tmp)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(f, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
