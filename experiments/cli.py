"""Command-line pieces shared by ``experiments.run`` and ``experiments.bench``."""

from __future__ import annotations

import argparse

import numpy as np

__all__ = ["UsageError", "Parser", "positive_int", "nonneg_int", "nonneg_float", "seed_list"]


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
