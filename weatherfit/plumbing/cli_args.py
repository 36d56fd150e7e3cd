"""Command-line values checked before any work: argparse types and a one-line error.

Every CLI of the project (``weatherfit``, ``training``, ``evaluation``, ``reports``)
builds its parser with :class:`OneLineParser` and types its numeric flags with the
factories below, so a bad value is answered with one line that names the flag, the
value and what is allowed, and exit status 2, before anything is read, fetched or
written.
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn
from collections.abc import Callable

#: Exit status of a command refused before it started (bad value, folder in use, ...).
EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block), exit status 2.

    Subparsers made from it are of the same class (argparse's default), so the rule
    holds for every subcommand.
    """

    def error(self, message: str) -> NoReturn:
        """Print one usage line naming the problem and exit 2 (argparse's contract)."""
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def refuse(prog: str, message: str) -> int:
    """Print ``prog: message`` on stderr as one line and return :data:`EXIT_USAGE`."""
    print(f"{prog}: {' '.join(str(message).split())}", file=sys.stderr)
    return EXIT_USAGE


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def int_range(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in ``lo..hi`` (either bound may be open)."""
    def check(text: str) -> int:
        value = _int(text)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            if hi is None:
                want = f">= {lo}"
            elif lo is None:
                want = f"<= {hi}"
            else:
                want = f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"must be a whole number {want}, got {text!r}")
        return value

    check.__name__ = "whole number"
    return check


def float_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number between ``lo`` and ``hi`` (NaN and inf refused).

    ``lo_open`` / ``hi_open`` exclude the bound itself.
    """
    def check(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        bad = not math.isfinite(value)
        if lo is not None:
            bad |= value <= lo if lo_open else value < lo
        if hi is not None:
            bad |= value >= hi if hi_open else value > hi
        if bad:
            parts = []
            if lo is not None:
                parts.append(f"{'>' if lo_open else '>='} {lo:g}")
            if hi is not None:
                parts.append(f"{'<' if hi_open else '<='} {hi:g}")
            want = " and ".join(parts) if parts else "finite"
            raise argparse.ArgumentTypeError(f"must be a finite number {want}, got {text!r}")
        return value

    check.__name__ = "number"
    return check


#: Common shapes.
positive_int = int_range(1)
nonnegative_int = int_range(0)
positive_float = float_range(0.0, lo_open=True)
nonnegative_float = float_range(0.0)
#: numpy's seeds are non-negative and below 2**32 for ``RandomState``-style use.
seed_int = int_range(0, 2**32 - 1)
#: A day count or day of year in a 365-day year.
day_of_year = int_range(1, 365)
