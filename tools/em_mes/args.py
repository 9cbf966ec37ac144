"""The command line's argument parsing: one line for every bad argument, and the types that
refuse what a run cannot use (no cycles, a negative step)."""

from __future__ import annotations

import argparse
import math
import re


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error ("em-mes run: argument --cycles: ...") and exit status 2."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # "-1e-5" is a (bad) value, not an option: argparse's own pattern knows no exponents.
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$", re.IGNORECASE)

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (`{self.prog} --help` lists the options)\n")


def positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1 or str(n) != text.strip().lstrip("+"):
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {text!r}")
    return n


def nonnegative_int(text: str) -> int:
    if text.strip() == "0":
        return 0
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, not {text!r}") from None


def positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not (0 < x < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text!r}")
    return x


def step_list(text: str) -> tuple[float, ...]:
    """A comma-separated list of positive finite steps [s], returned largest first."""
    try:
        steps = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated steps in seconds, not {text!r}") from None
    if not all(math.isfinite(h) and h > 0 for h in steps):
        raise argparse.ArgumentTypeError(f"every step must be a positive finite number of seconds, not {text!r}")
    return tuple(sorted(set(steps), reverse=True))
