"""SIGTERM as an exception, for command lines.

Python's default SIGTERM action ends the process at once: no ``finally`` block runs, so a
file being written atomically leaves its temporary file behind (a 50-130 MB
``.door-<key>.npz.<pid>@<host>.<rand>.tmp`` for a cached render). Inside
:func:`terminate_raises` SIGTERM raises :class:`Terminated` in the main thread instead; it
is a ``KeyboardInterrupt``, so the cleanup written for Ctrl-C (``atomic_write`` removes its
temporary file, a command line prints one line) covers it too.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["Terminated", "terminate_raises", "stopped"]


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM inside :func:`terminate_raises`."""

    exit_code = 128 + signal.SIGTERM  # the shell's code for "killed by SIGTERM": 143


def _raise_terminated(signum, frame):
    # A second SIGTERM while unwinding ends the process the usual way; a temporary file it
    # leaves is removed the next time the cache is opened (its writer is dead).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise Terminated(f"received signal {signum}")


@contextlib.contextmanager
def terminate_raises() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while the block runs (main thread only;
    elsewhere the block runs unchanged, since only the main thread can set handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stopped(stop: KeyboardInterrupt) -> tuple[str, int]:
    """What a command says and returns when ``stop`` ends it: ("terminated", 143) for
    SIGTERM inside :func:`terminate_raises`, ("interrupted", 130) for Ctrl-C."""
    if isinstance(stop, Terminated):
        return "terminated", stop.exit_code
    return "interrupted", 128 + signal.SIGINT
