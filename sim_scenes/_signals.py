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
import os
import signal
import threading
from collections.abc import Iterator

__all__ = ["Terminated", "terminate_raises", "interrupts_deferred", "stopped"]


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


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM until the block ends, then act on them as they would have
    acted (raise KeyboardInterrupt / :class:`Terminated`, or end the process).

    For code that is not safe to interrupt: a signal that lands inside ``zipfile``'s close
    (in ``np.savez``) makes the close raise a ValueError of its own, which hides the
    interrupt, and the half-closed archive prints a traceback when it is collected. Main
    thread only (only it runs Python signal handlers); elsewhere the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(signum)
        if handler is None or handler == signal.SIG_IGN:
            continue  # not set from Python, or ignored: left as it is
        previous[signum] = handler
        signal.signal(signum, lambda n, frame: received.append(n))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(received):
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif signum == signal.SIGINT:
                raise KeyboardInterrupt
            else:
                os.kill(os.getpid(), signum)  # the default action, now restored


def stopped(stop: KeyboardInterrupt) -> tuple[str, int]:
    """What a command says and returns when ``stop`` ends it: ("terminated", 143) for
    SIGTERM inside :func:`terminate_raises`, ("interrupted", 130) for Ctrl-C."""
    if isinstance(stop, Terminated):
        return "terminated", stop.exit_code
    return "interrupted", 128 + signal.SIGINT
