"""Command-line pieces shared by ``experiments.run`` and ``experiments.bench``: argument
types, the output-directory check, the progress-bar switch and :func:`cli_main`, which
turns every error, Ctrl-C and SIGTERM into one line on stderr and an exit code."""

from __future__ import annotations

import argparse
import contextlib
import functools
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from geotrack.errors import GeoTrackError

__all__ = [
    "UsageError",
    "Parser",
    "positive_int",
    "nonneg_int",
    "nonneg_float",
    "seed_list",
    "check_out",
    "progress_bars",
    "cli_main",
]


class UsageError(Exception):
    """A bad command line; main() prints it on one line and returns 1."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises :class:`UsageError` instead of exiting."""

    def error(self, message):
        raise UsageError(message)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def nonneg_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def seed_list(text: str) -> list[int]:
    """Seeds from ``"100-109"``, ``"100,101"`` or a mix (``"0-2,7"``), in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected seeds like 100-109 or 100,101; got {text!r}"
            ) from None
        if a < 0 or b < a:
            raise argparse.ArgumentTypeError(
                f"expected seeds >= 0 and ranges LOW-HIGH with LOW <= HIGH; got {text!r}"
            )
        seeds += [s for s in range(a, b + 1) if s not in seeds]
    return seeds


def check_out(*directories) -> None:
    """Refuse output directories that cannot be written (an existing file, a path inside
    one, no permission) before any rendering or tracking; creates nothing
    (:func:`sim_scenes.export.check_writable`)."""
    from sim_scenes.export import check_writable

    for d in directories:
        check_writable(d, create=False)


def check_files(*paths) -> None:
    """:func:`check_out` for the directories of the output files given (None: not asked
    for)."""
    check_out(*(Path(p).parent for p in paths if p))


def write_rows(path, rows) -> None:
    """One CSV of ``rows`` (dicts) at ``path`` (None: nothing), written atomically, for the
    small studies' ``--out``."""
    if path:
        import pandas as pd

        from geotrack.io import write_csv

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_csv(path, pd.DataFrame(rows), float_format="%.6g")


@contextlib.contextmanager
def progress_bars(enabled: bool) -> Iterator[None]:
    """With ``enabled=False`` no tqdm bar made in the block is shown.

    Bars with a ``progress`` flag follow it anyway; this also covers those of library code
    that has none, such as the scene renderer's "render <scene>" bar, without a change to
    the rendering code (its sources are part of the render cache key). It changes tqdm's
    default ``disable`` for the block, as ``TQDM_DISABLE=1`` does when set before tqdm is
    imported; an explicit ``disable=`` argument still wins.
    """
    if enabled:
        yield
        return
    from tqdm import std

    init = std.tqdm.__dict__["__init__"]
    std.tqdm.__init__ = functools.partialmethod(init, disable=True)
    try:
        yield
    finally:
        std.tqdm.__init__ = init


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def cli_main(
    prog: str,
    parser: argparse.ArgumentParser,
    run: Callable,
    argv=None,
    *,
    interrupted: str = "no result file was written",
) -> int:
    """Parse ``argv`` and return ``run(args)``, or an exit code after one line on stderr.

    Bad arguments (:class:`UsageError`), a :class:`GeoTrackError` or an ``OSError`` exit
    with 1; Ctrl-C with 130 and SIGTERM with 143 (raised as an exception inside the run, so
    the ``finally`` blocks that remove temporary files run); any other exception with 1 and
    its type and message, the traceback only with ``--debug`` (also raised for the others).
    """
    from sim_scenes._signals import stopped, terminate_raises

    words = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in words
    try:
        with terminate_raises():
            return run(parser.parse_args(words))
    except UsageError as exc:
        print(f"{prog}: error: {_one_line(exc)} (see --help)", file=sys.stderr)
        return 1
    except KeyboardInterrupt as stop:
        what, code = stopped(stop)
        print(f"{prog}: {what}; {interrupted}", file=sys.stderr)
        return code
    except (GeoTrackError, OSError) as exc:
        if debug:
            raise
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # no traceback for a command-line user unless asked
        if debug:
            raise
        print(
            f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)} (rerun with "
            "--debug for the traceback)",
            file=sys.stderr,
        )
        return 1
