"""On-disk cache of rendered sequences, outside git.

Location: ``$GEOTRACK_CACHE`` (default ``~/.cache/geotrack``), sub-directory ``sequences``.
A sequence's key is the SHA-256 of its full render config and of the code version, the
hash of every ``.py`` and ``.xml`` file of this package: editing a scene or the renderer
invalidates its entries. Files are written atomically, so concurrent renders of the same
key at worst do the work twice.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

__all__ = ["cache_dir", "code_version", "key", "path_for"]


def cache_dir() -> Path:
    """The cache root, from ``$GEOTRACK_CACHE`` or ``~/.cache/geotrack``."""
    root = os.environ.get("GEOTRACK_CACHE", "").strip()
    return Path(root).expanduser() if root else Path.home() / ".cache" / "geotrack"


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of this package's source and MJCF files (sorted by name)."""
    h = hashlib.sha256()
    pkg = Path(__file__).parent
    for f in sorted(list(pkg.glob("*.py")) + list(pkg.glob("*.xml"))):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def key(config: dict) -> str:
    payload = json.dumps({"config": config, "code": code_version()}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def path_for(config: dict) -> Path:
    """Where the sequence of ``config`` lives in the cache."""
    return cache_dir() / "sequences" / f"{config['scene']}-{key(config)}.npz"
