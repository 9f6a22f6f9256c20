"""On-disk cache of rendered sequences, outside git.

Location: ``$GEOTRACK_CACHE`` (default ``~/.cache/geotrack``), sub-directory ``sequences``;
one ``<scene>-<key>.npz`` per render config (a 640x480 clip is 120-130 MB, mostly depth).
``python -m sim_scenes cache list`` shows the entries, ``cache clear`` removes them.

A sequence's key is the SHA-256 of its render config (:data:`KEY_FIELDS`) and of what
else decides its pixels:

- the code: every ``.py`` and ``.xml`` file of this package, and the ``geotrack`` modules
  these import, followed through their own imports (camera, surfaces, prior, ...); the
  tracker is not among them, so editing it keeps the renders;
- the MuJoCo version;
- the OpenGL backend (``MUJOCO_GL``): EGL and OSMesa rasterise edges differently, ~1 % of
  the mask pixels;
- the BLAS kernels, when they are not the reference ones (``geotrack._blas``): the scenes'
  inverse kinematics amplify their rounding (a door trajectory moved by 7-73 mrad under
  OpenBLAS's AVX-512 kernels), so a render made by a process that loaded numpy before
  geotrack is never read by one that pinned the kernels, nor the other way round.

The key depends on file contents and relative names only, so it is the same in every
process and on every machine with the same versions and kernels.

Files are written atomically (:func:`sim_scenes.sequence.atomic_write`), so concurrent
renders of the same key at worst do the work twice. A damaged file (truncated, bit-flipped:
zip's CRC-32 catches it on read) is reported in one log line and rendered again; temporary
files that a killed writer left behind are removed whenever the cache is opened.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
import logging
import os
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from geotrack import _gl
from geotrack._blas import REFERENCE_CORETYPE
from geotrack.errors import GeoTrackError
from sim_scenes.sequence import FORMAT_VERSION, read_metadata, stale_temporary_files

__all__ = [
    "KEY_FIELDS",
    "cache_dir",
    "sequences_dir",
    "code_version",
    "key",
    "path_for",
    "remove_stale_temporary_files",
    "Entry",
    "entries",
]

log = logging.getLogger(__name__)

# The render config fields a key is made of (sim_scenes.render passes exactly these).
KEY_FIELDS = ("scene", "seed", "n_frames", "width", "height", "fps", "noise_sigma", "shading")


def cache_dir() -> Path:
    """The cache root, from ``$GEOTRACK_CACHE`` or ``~/.cache/geotrack``."""
    root = os.environ.get("GEOTRACK_CACHE", "").strip()
    return Path(root).expanduser() if root else Path.home() / ".cache" / "geotrack"


def sequences_dir() -> Path:
    """Where the rendered sequences live: ``cache_dir() / "sequences"``."""
    return cache_dir() / "sequences"


def _package_dir(name: str) -> Path:
    return Path(importlib.util.find_spec(name).origin).parent


def _imported_modules(source: str, module: str) -> set[str]:
    """Dotted names of the geotrack modules (or attributes) ``source`` imports, anywhere
    in the file (function-level imports too); relative imports resolved from ``module``."""
    package = module.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names |= {f"{base}.{a.name}" for a in node.names}
    return {n for n in names if n.startswith("geotrack.")}


def _geotrack_closure(sources: list[Path]) -> list[Path]:
    """The geotrack module files reachable from ``sources`` by imports. Package
    ``__init__`` files only re-export and are neither hashed nor followed."""
    root = _package_dir("geotrack").parent
    todo = [(p.read_text(encoding="utf-8"), "sim_scenes._") for p in sources]
    seen: dict[str, Path] = {}
    while todo:
        text, module = todo.pop()
        for name in sorted(_imported_modules(text, module) - set(seen)):
            path = root.joinpath(*name.split(".")).with_suffix(".py")
            if path.is_file():  # else a package or an attribute such as geotrack.track
                seen[name] = path
                todo.append((path.read_text(encoding="utf-8"), name))
    return [seen[n] for n in sorted(seen)]


#: sim_scenes modules that never decide a pixel of a render: the command line, the video
#: and file export of a finished sequence, signal handling, this cache.
_NOT_RENDERING = frozenset({"__main__.py", "export.py", "_signals.py", "_cache.py"})


def render_sources() -> list[Path]:
    """The files a render runs: sim_scenes' rendering modules, MJCF and assets, and the
    geotrack modules they import (directly or through each other)."""
    pkg = _package_dir("sim_scenes")
    sources = [f for f in sorted(pkg.glob("*.py")) if f.name not in _NOT_RENDERING]
    own = sources + sorted(pkg.glob("*.xml")) + sorted(pkg.glob("assets/*"))
    return own + _geotrack_closure(sources)


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the sources a render runs (see the module docstring), by relative path."""
    h = hashlib.sha256()
    for f in render_sources():
        h.update(f"{f.parent.name}/{f.name}".encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def blas_kernels() -> str | None:
    """The BLAS libraries and kernels loaded in this process (``"openblas SkylakeX"``),
    when they are not all OpenBLAS with :data:`geotrack._blas.REFERENCE_CORETYPE`; None
    when they are (a key then stays what it was before kernels were part of it)."""
    from threadpoolctl import threadpool_info

    found = sorted(
        {
            f"{i.get('internal_api')} {i.get('architecture')}"
            for i in threadpool_info()
            if i.get("user_api") == "blas"
        }
    )
    return None if found == [f"openblas {REFERENCE_CORETYPE}"] else ", ".join(found)


def key(config: dict) -> str:
    """The cache key of a render ``config`` (a dict with the :data:`KEY_FIELDS`, and
    ``n_cameras`` for a render of several cameras: one camera keeps the key it had before
    there were several)."""
    import mujoco  # after geotrack chose the backend (imported above)

    fields = {k: config[k] for k in KEY_FIELDS}
    if config.get("n_cameras", 1) != 1:
        fields["n_cameras"] = config["n_cameras"]
    identity = {
        "config": fields,
        "code": code_version(),
        "mujoco": mujoco.__version__,
        "gl": _gl.backend(),
    }
    kernels = blas_kernels()
    if kernels is not None:
        identity["blas"] = kernels
    payload = json.dumps(identity, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def path_for(config: dict) -> Path:
    """Where the sequence of ``config`` lives in the cache."""
    return sequences_dir() / f"{config['scene']}-{key(config)}.npz"


def remove_stale_temporary_files(directory: Path | None = None) -> list[tuple[Path, int]]:
    """Delete the temporary files killed writers left in ``directory`` (default
    :func:`sequences_dir`); returns each removed path with its size in bytes."""
    removed = []
    for path in stale_temporary_files(sequences_dir() if directory is None else directory):
        try:
            size = path.stat().st_size
            path.unlink()
        except FileNotFoundError:  # another process cleaned it first
            continue
        log.info("removed the stale temporary file %s (%.1f MB)", path, size / 1e6)
        removed.append((path, size))
    return removed


@dataclass(frozen=True)
class Entry:
    """One cached sequence file.

    Attributes
    ----------
    path : Path
    scene, key : str
        From the file name ``<scene>-<key>.npz``.
    size_bytes : int
    modified : float
        Last modification time, seconds since the epoch.
    config : dict or None
        The render config stored in the file; None when it cannot be read.
    state : str
        ``"current"`` (this code, MuJoCo version and backend would read it), ``"stale"``
        (made by other code, versions or an older file format: never read again) or
        ``"damaged"`` (its metadata cannot be read; the arrays are not checked here).
    """

    path: Path
    scene: str
    key: str
    size_bytes: int
    modified: float
    config: dict | None
    state: str

    @property
    def age_days(self) -> float:
        return (time.time() - self.modified) / 86400.0


def entries(directory: Path | None = None) -> list[Entry]:
    """The cached sequences in ``directory`` (default :func:`sequences_dir`), by name."""
    directory = sequences_dir() if directory is None else Path(directory)
    if not directory.is_dir():
        return []
    out = []
    for path in sorted(directory.glob("[!.]*.npz")):
        scene, _, file_key = path.stem.rpartition("-")
        try:
            stat = path.stat()
        except FileNotFoundError:  # removed meanwhile
            continue
        try:
            meta = read_metadata(path)
            config = meta["config"]
            current = meta.get("format_version") == FORMAT_VERSION and key(config) == file_key
            state = "current" if current else "stale"
        except (GeoTrackError, KeyError, TypeError):
            config, state = None, "damaged"
        out.append(Entry(path, scene, file_key, stat.st_size, stat.st_mtime, config, state))
    return out
